// Helper of the PyTorch parity test (clip_parity.py): loads a CLIP-layout model
// directory and an inputs file, writes embeddings, both losses and the gradient
// of every tensor for both losses to an output safetensors file.
//   model_clip_parity MODEL_DIR INPUTS.safetensors OUT.safetensors
// Inputs: images (B, 3, R, R); text_long, text_short (B, L) token ids as F32,
// zero-padded after the end token.
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <vector>

#include "olivia/model/clip.hpp"
#include "olivia/model/losses.hpp"
#include "olivia/model/safetensors.hpp"

namespace om = olivia::model;

namespace {
std::vector<std::vector<int32_t>> read_tokens(const om::SafetensorsFile& f, const std::string& name) {
  const auto& info = f.info(name);
  const auto v = f.read_floats(name);
  const auto b = static_cast<size_t>(info.shape[0]), l = static_cast<size_t>(info.shape[1]);
  std::vector<std::vector<int32_t>> rows(b);
  for (size_t i = 0; i < b; ++i)
    for (size_t j = 0; j < l; ++j) rows[i].push_back(static_cast<int32_t>(v[i * l + j]));
  return rows;
}

struct Out {
  std::vector<std::unique_ptr<om::Param>> store;
  om::ParamList list;
  void add(const std::string& name, const om::Mat& m) {
    auto p = std::make_unique<om::Param>(std::vector<int64_t>{m.rows(), m.cols()});
    p->value = m;
    list.push_back({name, p.get()});
    store.push_back(std::move(p));
  }
  void add_scalar(const std::string& name, double v) { add(name, om::Mat::Constant(1, 1, static_cast<float>(v))); }
};
}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s MODEL_DIR INPUTS OUT\n", argv[0]);
    return 2;
  }
  try {
    auto model = om::ClipModel::load(argv[1]);
    const auto in = om::SafetensorsFile::load(argv[2]);
    const auto& ishape = in.info("images").shape;
    const int batch = static_cast<int>(ishape[0]);
    const std::vector<float> images = in.read_floats("images");
    const auto tl = read_tokens(in, "text_long"), ts = read_tokens(in, "text_short");
    Out out;
    out.add("image_embeddings", model->embed_images(images, batch));
    out.add("text_embeddings", model->embed_texts(tl));

    om::ParamList ps = model->parameters();
    // Eq. 3: SC-CLIP loss, label smoothing 0.1 as Long-CLIP
    {
      om::zero_grads(ps);
      om::ImageEncoder::Cache ci;
      om::TextEncoder::Cache cl, cs;
      const om::Mat ei = model->visual.forward(images, batch, &ci);
      const om::Mat el = model->text.forward(tl, &cl);
      const om::Mat es = model->text.forward(ts, &cs);
      om::ScClipLossConfig cfg;
      cfg.label_smoothing = 0.1f;
      const auto r = om::sc_clip_loss(ei, el, es, model->logit_scale.value(0, 0), cfg);
      model->visual.backward(r.d_image, ci);
      model->text.backward(r.d_text_long, cl);
      model->text.backward(r.d_text_short, cs);
      model->logit_scale.grad(0, 0) += static_cast<float>(r.d_logit_scale);
      out.add_scalar("sc_loss", r.loss);
      for (const auto& np : ps) out.add("sc.grad." + np.name, np.param->grad);
    }
    // Eq. 4: SIT loss, temperature frozen
    {
      om::zero_grads(ps);
      om::ImageEncoder::Cache ci;
      om::TextEncoder::Cache cl;
      const om::Mat ei = model->visual.forward(images, batch, &ci);
      const om::Mat el = model->text.forward(tl, &cl);
      const auto r = om::sit_loss(ei, el, model->logit_scale.value(0, 0));
      model->visual.backward(r.d_image, ci);
      model->text.backward(r.d_text, cl);
      out.add_scalar("sit_loss", r.loss);
      for (const auto& np : ps)
        if (np.name != "logit_scale") out.add("sit.grad." + np.name, np.param->grad);
    }
    om::write_safetensors(argv[3], out.list);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "model_clip_parity: %s\n", e.what());
    return 1;
  }
  return 0;
}
