#include <algorithm>
#include <cmath>

#include "adaptive_mvs/common/error.h"
#include "adaptive_mvs/geometry/pose.h"
#include "adaptive_mvs/synthetic/photo_textures.h"
#include "domain_recipes.h"

namespace adaptive_mvs {
namespace synthetic_recipes {
namespace {

// A photograph of the library as a texture `width_m` metres wide, at a plausible brightness,
// turned and shifted at random.
Texture PhotoTexture(const PhotoLibrary& photos, double width_m, Rng& rng) {
  Texture t;
  t.kind = TextureKind::kPhoto;
  // Detailed photographs are preferred: smooth abstract art is taken only now and then, since
  // real surfaces carry texture at every scale.
  for (int attempt = 0; attempt < 8; ++attempt) {
    const int last = static_cast<int>(photos.size()) - 1;
    t.photo = photos.Load(static_cast<size_t>(rng.UniformInt(0, last)));
    if (rng.Uniform() < std::clamp((t.photo->detail - 0.012) / 0.04, 0.05, 1.0)) break;
  }
  t.scale = width_m;
  // Brightness of a plausible surface whatever the picture's exposure, with a slight tint.
  const Eigen::Vector3f& m = t.photo->mean;
  const double luminance = 0.2126 * m.x() + 0.7152 * m.y() + 0.0722 * m.z();
  const double gain = std::clamp(rng.Uniform(0.2, 0.7) / std::max(0.02, luminance), 0.3, 4.0);
  for (int c = 0; c < 3; ++c) {
    t.color_a[c] = static_cast<float>(gain * std::clamp(1.0 + 0.08 * rng.Normal(), 0.8, 1.2));
  }
  t.photo_rotation = rng.Bernoulli(0.3) ? rng.UniformInt(0, 3) * M_PI / 2 : rng.Uniform(-0.1, 0.1);
  t.photo_offset = {rng.Uniform(0, 1), rng.Uniform(0, 1)};
  t.detail = 0;
  return t;
}

}  // namespace

void ApplyRealism(const SyntheticSequenceRequest& r, double photo_share, uint64_t seed,
                  SyntheticSequence* s) {
  Rng rng(seed);
  const PhotoLibrary* photos = nullptr;
  if (photo_share > 0) {
    photos = r.photo_library ? r.photo_library : &PhotoLibrary::Installed();
    if (photos->empty()) {
      throw InputError("synthetic sequence",
                       "photo textures were asked for but no photograph was found (" +
                           photos->Describe() +
                           "); install the wallpaper packages with scripts/setup.sh, point "
                           "AMVS_PHOTO_DIRS at folders of photographs, or set the photo share "
                           "to 0");
    }
  }
  const double untextured_share = r.realism ? 0.1 : 0.0;
  for (Primitive& p : s->scene.primitives) {
    const Eigen::Vector3d& h = p.half_extents;
    const double size = 2 * (p.kind == PrimitiveKind::kSphere ? h.x() : h.maxCoeff());
    auto restyle = [&](Texture& t, double width_lo, double width_hi) {
      const double u = rng.Uniform();
      if (photos && u < photo_share) {
        t = PhotoTexture(*photos, rng.Uniform(width_lo, width_hi), rng);
      } else if (u < photo_share + untextured_share) {
        t.kind = TextureKind::kSolid;  // a plain surface: nothing for stereo to match
        t.detail = 0.02;
      }
    };
    if (!p.face_textures.empty()) {
      // Walls take pictures often; floors and ceilings (faces -z, +z) seldom, as in real rooms.
      for (size_t f = 0; f < p.face_textures.size(); ++f) {
        if (f >= 4 && !rng.Bernoulli(0.3)) continue;
        restyle(p.face_textures[f], 0.8, 3.5);
      }
    } else if (p.kind == PrimitiveKind::kQuad && size > 4) {
      if (rng.Bernoulli(0.3)) restyle(p.texture, 1.5, 6.0);  // ground, road: seldom a picture
    } else {
      restyle(p.texture, 0.7 * size, 2.5 * size);
    }
    if (!r.realism || p.inside_out) continue;
    if (rng.Bernoulli(0.2)) {
      p.specular = static_cast<float>(rng.Uniform(0.15, 0.7));
      p.shininess = rng.Uniform(15, 200);
    }
    if (rng.Bernoulli(0.05)) p.reflectivity = static_cast<float>(rng.Uniform(0.15, 0.5));
  }
  if (!r.realism) return;

  // Sensor noise of this camera, auto-exposure drifting over time with occasional steps.
  const double read_noise = rng.Uniform(0.002, 0.02), shot_noise = rng.Uniform(0.0, 0.03);
  const double f1 = rng.Uniform(0.05, 0.3), f2 = rng.Uniform(0.4, 1.0);
  const double p1 = rng.Uniform(0, 2 * M_PI), p2 = rng.Uniform(0, 2 * M_PI);
  const double drift = rng.Uniform(0.05, 0.3);
  const bool timed = s->T_world_cam_prev.size() == s->T_world_cam.size();
  const bool blur = timed && rng.Bernoulli(0.6);
  const double shutter = rng.Uniform(0.3, 1.0);  // share of the 1/30 s frame the shutter is open
  double step = 1.0;
  for (size_t i = 0; i < s->render_options.size(); ++i) {
    RenderOptions& o = s->render_options[i];
    const double t = timed ? i * r.frame_stride / 30.0 : 0.5 * i;
    if (rng.Bernoulli(0.03)) step = rng.Uniform(0.8, 1.25);
    o.exposure *= step * std::exp(drift * std::sin(2 * M_PI * f1 * t + p1) +
                                  0.3 * drift * std::sin(2 * M_PI * f2 * t + p2));
    o.noise_sigma = std::max(o.noise_sigma, read_noise);
    o.shot_noise = std::max(o.shot_noise, shot_noise);
    if (!blur) continue;
    const Eigen::Isometry3d& T = s->T_world_cam[i];
    o.shutter_open = InterpolatePose(T, s->T_world_cam_prev[i], shutter / 2);
    o.shutter_close = InterpolatePose(T, s->T_world_cam_next[i], shutter / 2);
    // Blur only where it shows: over half a pixel of motion at 1 m.
    const Eigen::Isometry3d delta = o.shutter_open.inverse() * o.shutter_close;
    const double angle = Eigen::AngleAxisd(delta.linear()).angle();
    const double pixels = s->camera.fx() * (angle + delta.translation().norm() / 1.0);
    if (pixels > 0.5) {
      o.motion_blur = true;
      o.supersampling = std::max(o.supersampling, 2);
    }
  }
}

}  // namespace synthetic_recipes
}  // namespace adaptive_mvs
