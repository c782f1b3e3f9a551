// Readers for the MVSNet data layouts: the DTU training set, DTU test scans (also what
// `amvs render` writes) and BlendedMVS.
//
// dtu-train   <root>/Cameras/train/{view:08}_cam.txt, <root>/Cameras/pair.txt (shared by all
//             scans), <root>/Rectified/scan{N}_train/rect_{view+1:03}_{light}_r5000.png,
//             <root>/Depths/scan{N}_train/depth_map_{view:04}.pfm (GT, 1/4 resolution).
//             These cams hold K at the 160x128 depth-map resolution while the images are
//             640x512: K is scaled by MvsnetOptions::dtu_train_k_scale (4) to image resolution.
//             The GT depth stays at 160x128 (its K is the file's K).
// dtu-test    <root>/<scene>/{cams/{:08}_cam.txt, images/{:08}.jpg|.png, pair.txt}, optional
//             <scene>/depths/{:08}.pfm GT depth (0 = invalid). Any subfolder holding cams/,
//             images/ and pair.txt is a scene; <root> may also be one scene folder itself.
// blendedmvs  <root>/<PID>/{blended_images/{:08}.jpg, cams/{:08}_cam.txt, cams/pair.txt,
//             rendered_depth_maps/{:08}.pfm}; *_masked.jpg images are ignored. <root> may be one
//             PID folder.
//
// cam.txt extrinsics are world-to-camera (inverted into T_world_cam); depths stay in the data's
// own units (mm for DTU). Hypotheses: DEPTH_MIN + i * DEPTH_INTERVAL * interval_scale,
// i in [0, D), D = config.num_depths or the cam file's DEPTH_NUM or kDefaultNumDepths; a
// config range (depth_min and depth_max both set) overrides the cam file's.
// Sources are the first N usable views of pair.txt, in its order; references with fewer than N
// usable sources, a non-positive DEPTH_MIN or DEPTH_INTERVAL, an unreadable cam file or an empty
// (0-byte) or missing image are listed in skipped() and left out.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "adaptive_mvs/data/dataset.h"
#include "adaptive_mvs/data/mvsnet_io.h"

namespace adaptive_mvs {

enum class MvsnetLayout { kDtuTrain, kDtuTest, kBlendedMvs };

class MvsnetDataset : public MultiViewDataset {
 public:
  // Throws InputError if `root` does not hold the layout or no sample is usable.
  MvsnetDataset(MvsnetLayout layout, const std::string& root, const DatasetConfig& config = {});

  std::string format() const override;
  size_t size() const override { return samples_.size(); }
  MultiViewSample Load(size_t i) const override;  // thread-safe
  std::string SampleName(size_t i) const override;
  std::vector<std::string> scenes() const override;
  std::string Describe() const override;

  // Whether `dir` is one scene of the DTU-test layout (cams/, images/, pair.txt) or one
  // BlendedMVS PID folder (blended_images/, cams/pair.txt).
  static bool IsDtuTestScene(const std::string& dir);
  static bool IsBlendedMvsScene(const std::string& dir);

 private:
  struct Scene {
    std::string name;
    std::string dir;
    std::vector<int> view_ids;    // views with a cam file, ascending
    std::vector<MvsnetCam> cams;  // parallel to view_ids
  };
  struct Sample {
    int scene = 0;
    int light = -1;              // DTU training only
    std::vector<int> views;      // reference first, then the sources
    std::vector<int> cam_index;  // index into Scene::cams for each view
  };

  std::string ImagePath(const Scene& scene, int view, int light) const;
  std::string CamPath(const Scene& scene, int view) const;
  std::string PairPath(const Scene& scene) const;
  std::string DepthPath(const Scene& scene, int view) const;
  void IndexScene(Scene scene);
  struct CamCache;
  // Fills `sample` (scene and light set) with the reference of `entry` and up to num_sources of
  // its sources; false (and Skip()) when the reference or too many sources cannot be used.
  // Counts the sources left out in *left_out, the first one described in *first_left_out.
  bool MakeSample(const PairEntry& entry, const std::string& pair_path, CamCache* cams,
                  Sample* sample, int64_t* left_out, std::string* first_left_out);

  MvsnetLayout layout_;
  std::string root_;
  DatasetConfig config_;
  std::vector<Scene> scenes_;
  std::vector<Sample> samples_;
};

}  // namespace adaptive_mvs
