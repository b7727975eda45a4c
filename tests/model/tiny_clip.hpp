// A CLIP small enough for gradient checks and quick fine-tuning tests: D = 8, 8x8
// images in 4x4 patches, width 16, two heads, two layers, 20 tokens of context 12.
#pragma once

#include "olivia/model/clip.hpp"

namespace olivia::test {

inline model::ClipConfig tiny_clip_config() {
  model::ClipConfig c;
  c.embed_dim = 8;
  c.image_resolution = 8;
  c.vision_patch_size = 4;
  c.vision_width = 16;
  c.vision_heads = 2;
  c.vision_layers = 2;
  c.context_length = 12;
  c.pos_keep = 4;
  c.vocab_size = 20;
  c.text_width = 16;
  c.text_heads = 2;
  c.text_layers = 2;
  return c;
}

}  // namespace olivia::test
