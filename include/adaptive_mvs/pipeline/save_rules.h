// When the user's map and adapted weights are written, shared by every caller that saves them
// (the node's services and its shutdown): an empty map never replaces a map saved earlier, and
// at shutdown weights that were never adapted leave an earlier file alone.
#pragma once

#include <string>

namespace adaptive_mvs {

class MappingPipeline;

struct SaveResult {
  bool saved = false;
  std::string message;  // what was saved where, or why nothing was (for the log / the answer)
};

// Saves the map as PLY (atomically, its folder created) unless it holds no points. Throws
// (InputError or the writer's error) when the save fails; nothing is replaced then.
SaveResult SaveMapUnlessEmpty(const MappingPipeline& pipeline, const std::string& path);

// Saves the serving weights (atomically, folder created). only_if_adapted: nothing when they
// are still the weights of model_path (version 0: no accepted update, no reset). Throws when
// the save fails.
SaveResult SaveServingWeights(const MappingPipeline& pipeline, const std::string& path,
                              bool only_if_adapted);

}  // namespace adaptive_mvs
