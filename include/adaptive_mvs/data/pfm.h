// PFM (portable float map) images: "Pf" = 1 channel, "PF" = 3 channels; a negative scale
// means little-endian; rows are stored bottom-up.
#pragma once

#include <opencv2/core/mat.hpp>
#include <string>

namespace adaptive_mvs {

// Returns CV_32FC1 or CV_32FC3 (channels in file order), top row first.
// Throws InputError naming the file for a missing, malformed or truncated file.
cv::Mat ReadPfm(const std::string& path);

// Writes CV_32FC1 or CV_32FC3 atomically. Throws InputError for other types.
void WritePfm(const std::string& path, const cv::Mat& image, bool little_endian = true);

}  // namespace adaptive_mvs
