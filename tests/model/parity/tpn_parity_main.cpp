// Helper of the TPN PyTorch parity test (tpn_parity.py): loads tpn.* weights and a
// TpnConfig, runs voxelisation + Tpn::forward on the given inputs, writes the K
// trajectories. Usage: model_tpn_parity CONFIG.json WEIGHTS INPUTS OUT
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "olivia/model/error.hpp"
#include "olivia/model/safetensors.hpp"
#include "olivia/model/tpn.hpp"

namespace om = olivia::model;

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s CONFIG.json WEIGHTS INPUTS OUT\n", argv[0]);
    return 2;
  }
  try {
    std::ifstream cf(argv[1]);
    nlohmann::json j;
    cf >> j;
    const om::TpnConfig c = j.get<om::TpnConfig>();
    om::Tpn tpn(c);
    om::ParamList ps;
    tpn.parameters(ps);
    om::SafetensorsFile::load(argv[2]).read_all(ps);
    const auto in = om::SafetensorsFile::load(argv[3]);
    om::Param img, pts, goal;
    in.read_into("image_emb", img);
    in.read_into("points", pts);  // (B, N*3)
    in.read_into("goal", goal);   // (B, 3)
    const int b = static_cast<int>(img.shape[0]);
    std::vector<om::PointCloud> clouds(static_cast<std::size_t>(b));
    std::vector<const om::PointCloud*> ptrs;
    std::vector<std::array<float, 3>> goals;
    const int n = static_cast<int>(pts.shape[1]) / 3;  // points per sample
    for (int i = 0; i < b; ++i) {
      for (int p = 0; p < n; ++p)
        clouds[i].push_back({pts.value(i, 3 * p), pts.value(i, 3 * p + 1), pts.value(i, 3 * p + 2)});
      ptrs.push_back(&clouds[i]);
      goals.push_back({goal.value(i, 0), goal.value(i, 1), goal.value(i, 2)});
    }
    const om::Mat bev = om::voxelize_bev(ptrs, c);
    const auto out = tpn.forward(img.value, bev, om::goal_features(goals), b, {}, nullptr);
    std::vector<om::Param> keep(out.trajectories.size() + 1);
    om::ParamList list;
    for (std::size_t k = 0; k < out.trajectories.size(); ++k) {
      keep[k].reset({b, 3 * c.poses()});
      keep[k].value = out.trajectories[k];
      list.push_back({"traj." + std::to_string(k), &keep[k]});
    }
    keep.back().reset({b * c.bev_cells * c.bev_cells, om::kBevFeatures});
    keep.back().value = bev;
    list.push_back({"bev", &keep.back()});
    om::write_safetensors(argv[4], list);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
