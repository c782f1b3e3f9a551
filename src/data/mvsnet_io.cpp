#include "adaptive_mvs/data/mvsnet_io.h"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "adaptive_mvs/common/atomic_file.h"
#include "adaptive_mvs/common/error.h"

namespace adaptive_mvs {
namespace {

std::vector<std::string> ReadTokens(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open " + what + " (missing or unreadable)");
  std::vector<std::string> tokens;
  std::string t;
  while (in >> t) tokens.push_back(t);
  return tokens;
}

double ParseNumber(const std::string& path, const std::string& token, const std::string& what) {
  try {
    size_t pos;
    const double v = std::stod(token, &pos);
    if (pos != token.size() || !std::isfinite(v)) throw std::invalid_argument(token);
    return v;
  } catch (const std::exception&) {
    throw InputError(path, "expected a number for " + what + ", found '" + token + "'");
  }
}

}  // namespace

MvsnetCam ReadMvsnetCam(const std::string& path) {
  const auto tokens = ReadTokens(path, "camera file");
  if (tokens.empty()) throw InputError(path, "camera file is empty");
  if (tokens[0] != "extrinsic") {
    throw InputError(
        path, "camera file must start with the keyword 'extrinsic', found '" + tokens[0] + "'");
  }
  if (tokens.size() < 18 || tokens[17] != "intrinsic") {
    throw InputError(path, "expected 16 extrinsic numbers followed by the keyword 'intrinsic'" +
                               std::string(tokens.size() < 18 ? " (file is truncated)" : ""));
  }
  const size_t numbers = tokens.size() - 2;
  if (numbers < 27) {
    throw InputError(path, "truncated camera file: " + std::to_string(numbers) +
                               " numbers, expected 16 extrinsic + 9 intrinsic + DEPTH_MIN "
                               "DEPTH_INTERVAL [DEPTH_NUM [DEPTH_MAX]]");
  }
  if (numbers > 29) {
    throw InputError(path, "camera file has " + std::to_string(numbers) +
                               " numbers; expected 27 to 29 (29 to 31 tokens with keywords)");
  }
  MvsnetCam cam;
  for (int i = 0; i < 16; ++i) {
    cam.T_cam_world(i / 4, i % 4) = ParseNumber(path, tokens[1 + i], "the extrinsic matrix");
  }
  for (int i = 0; i < 9; ++i) {
    cam.K(i / 3, i % 3) = ParseNumber(path, tokens[18 + i], "the intrinsic matrix");
  }
  cam.depth_min = ParseNumber(path, tokens[27], "DEPTH_MIN");
  cam.depth_interval = ParseNumber(path, tokens[28], "DEPTH_INTERVAL");
  if (numbers >= 28) {
    const double n = ParseNumber(path, tokens[29], "DEPTH_NUM");
    if (n < 0 || n != std::floor(n)) throw InputError(path, "DEPTH_NUM must be a whole number");
    if (n > kMaxDepthNum) {
      std::ostringstream gb;  // any size: a cast to an integer would overflow
      gb << std::setprecision(3) << n * 5.2e6 / 1e9;
      throw InputError(path, "DEPTH_NUM " + tokens[29] + " is more than " +
                                 std::to_string(kMaxDepthNum) +
                                 " hypotheses: the cost volume alone would need about " + gb.str() +
                                 " GB for a 320x256 view (32 channels x D x 80 x 64 floats and "
                                 "the regularisation's activations); fix the file");
    }
    cam.depth_num = static_cast<int>(n);
  }
  if (numbers >= 29) {
    cam.depth_max = ParseNumber(path, tokens[30], "DEPTH_MAX");
    if (cam.depth_max > 0 && !(cam.depth_max > cam.depth_min)) {
      throw InputError(path, "DEPTH_MAX " + tokens[30] + " is not above DEPTH_MIN " + tokens[27] +
                                 "; fix the depth line (DEPTH_MIN DEPTH_INTERVAL DEPTH_NUM "
                                 "DEPTH_MAX)");
    }
  }
  return cam;
}

void WriteMvsnetCam(const std::string& path, const MvsnetCam& cam) {
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << std::setprecision(10);
        out << "extrinsic\n";
        for (int r = 0; r < 4; ++r) {
          for (int c = 0; c < 4; ++c) out << cam.T_cam_world(r, c) << (c < 3 ? " " : "\n");
        }
        out << "\nintrinsic\n";
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 3; ++c) out << cam.K(r, c) << (c < 2 ? " " : "\n");
        }
        out << "\n" << cam.depth_min << " " << cam.depth_interval;
        if (cam.depth_num > 0) {
          out << " " << cam.depth_num;
          if (cam.depth_max > 0) out << " " << cam.depth_max;
        }
        out << "\n";
      },
      false);
}

std::vector<PairEntry> ReadPairFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open pair file (missing or unreadable)");
  std::vector<std::pair<int, std::string>> lines;  // (line number in the file, text)
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r\v\f") != std::string::npos) lines.emplace_back(number, line);
  }
  if (lines.empty()) throw InputError(path, "pair file is empty");
  auto tokens_of = [](const std::string& text) {
    std::istringstream s(text);
    std::vector<std::string> toks;
    std::string tok;
    while (s >> tok) toks.push_back(tok);
    return toks;
  };
  auto whole_number = [&](const std::string& tok, const std::string& what) {
    const double v = ParseNumber(path, tok, what);
    if (v < 0 || v != std::floor(v) || v > 1e9) {
      throw InputError(path, what + " must be a non-negative whole number, found '" + tok + "'");
    }
    return static_cast<int>(v);
  };
  const std::string first_where = "line " + std::to_string(lines[0].first);
  const auto first = tokens_of(lines[0].second);
  if (first.size() != 1) {
    throw InputError(path, first_where + ": expected the number of views alone, found " +
                               std::to_string(first.size()) + " values");
  }
  const size_t count = whole_number(first[0], "the number of views on " + first_where);
  if (lines.size() < 1 + 2 * count) {
    throw InputError(path, "truncated pair file: it announces " + std::to_string(count) +
                               " views but has entries for only " +
                               std::to_string((lines.size() - 1) / 2));
  }
  std::vector<PairEntry> pairs(count);
  std::map<int, int> ref_line;  // a reference listed twice would overwrite its own output
  for (size_t i = 0; i < count; ++i) {
    const auto& [ref_number, ref_text] = lines[1 + 2 * i];
    const std::string where = "line " + std::to_string(ref_number);
    const auto ref_toks = tokens_of(ref_text);
    if (ref_toks.size() != 1) {
      throw InputError(path, where + ": expected one reference view id, found " +
                                 std::to_string(ref_toks.size()) +
                                 " values (entries are a view id line, then its neighbour line)");
    }
    pairs[i].ref = whole_number(ref_toks[0], "the view id on " + where);
    const auto [seen, fresh] = ref_line.emplace(pairs[i].ref, ref_number);
    if (!fresh) {
      throw InputError(path, where + ": view " + ref_toks[0] +
                                 " is listed as a reference "
                                 "again (first on line " +
                                 std::to_string(seen->second) +
                                 "); each view may be a reference once");
    }
    const auto& [src_number, src_text] = lines[2 + 2 * i];
    const std::string where2 = "line " + std::to_string(src_number);
    const auto toks = tokens_of(src_text);
    if (toks.empty()) throw InputError(path, where2 + ": expected the neighbour count");
    const int n = whole_number(toks[0], "the neighbour count on " + where2);
    if (toks.size() != 1 + 2 * static_cast<size_t>(n)) {
      throw InputError(path, where2 + ": neighbour count " + toks[0] + " does not match the " +
                                 std::to_string(toks.size() - 1) + " values after it (expected " +
                                 std::to_string(2 * n) + ": id score pairs)");
    }
    for (int k = 0; k < n; ++k) {
      const int id = whole_number(toks[1 + 2 * k], "a view id on " + where2);
      const double score = ParseNumber(path, toks[2 + 2 * k], "a score on " + where2);
      pairs[i].sources.emplace_back(id, score);
    }
  }
  return pairs;
}

void WritePairFile(const std::string& path, const std::vector<PairEntry>& pairs) {
  WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << pairs.size() << "\n";
        for (const auto& p : pairs) {
          out << p.ref << "\n" << p.sources.size();
          for (const auto& [id, score] : p.sources) out << " " << id << " " << score;
          out << "\n";
        }
      },
      false);
}

}  // namespace adaptive_mvs
