// The C++ evaluator's time for a set of points: the reference of the Python package's
// evaluate benchmark (python/bench/evaluate_bench.py). Reads a model file and the points as raw
// float64 (N rows of M, row-major: numpy's tofile), evaluates f at every point with one
// workspace (LpvDs::Evaluate, the loop Model.evaluate runs), `repeats` times, and prints one
// JSON object with each repeat's seconds; --out writes the velocities as raw float64.
// Run: evaluate_points --model M.pb --points P.f64 [--repeats 5] [--out V.f64]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

int main(int argc, char** argv) {
  using attractor::core::LpvDs;
  std::string model_path;
  std::string points_path;
  std::string out_path;
  int repeats = 5;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const std::string value = argv[i + 1];
    if (flag == "--model") {
      model_path = value;
    } else if (flag == "--points") {
      points_path = value;
    } else if (flag == "--out") {
      out_path = value;
    } else if (flag == "--repeats") {
      repeats = std::stoi(value);
    } else {
      std::fprintf(stderr, "evaluate_points: unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  if (model_path.empty() || points_path.empty() || repeats < 1) {
    std::fprintf(stderr,
                 "usage: evaluate_points --model M.pb --points P.f64 [--repeats R >= 1] "
                 "[--out V.f64]\n");
    return 2;
  }
  try {
    const attractor::core::ModelFile file = attractor::core::LoadModel(model_path);
    const LpvDs model(file.params);
    const int dim = model.dim();
    std::ifstream in(points_path, std::ios::binary | std::ios::ate);
    ATTRACTOR_THROW_UNLESS(in.good(), points_path + ": cannot read");
    const auto bytes = static_cast<std::size_t>(in.tellg());
    ATTRACTOR_THROW_UNLESS(bytes % (sizeof(double) * static_cast<std::size_t>(dim)) == 0,
                           points_path + ": not a whole number of M-vectors of float64");
    const auto n =
        static_cast<Eigen::Index>(bytes / sizeof(double) / static_cast<std::size_t>(dim));
    Eigen::MatrixXd x(dim, n);  // row-major (N, M) is column-major M x N
    in.seekg(0);
    in.read(reinterpret_cast<char*>(x.data()), static_cast<std::streamsize>(bytes));
    Eigen::MatrixXd y(dim, n);
    std::vector<double> seconds;
    for (int r = 0; r < repeats; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      attractor::core::LpvDsWorkspace ws(model);
      for (Eigen::Index i = 0; i < n; ++i) model.Evaluate(x.col(i), ws, y.col(i));
      seconds.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    if (!out_path.empty()) {
      std::ofstream out(out_path, std::ios::binary);
      out.write(reinterpret_cast<const char*>(y.data()), static_cast<std::streamsize>(bytes));
      ATTRACTOR_THROW_UNLESS(out.good(), out_path + ": cannot write");
    }
    std::vector<double> sorted = seconds;
    std::sort(sorted.begin(), sorted.end());
    std::cout << nlohmann::json{{"program", "evaluate_points"},
                                {"K", model.size()},
                                {"M", dim},
                                {"points", n},
                                {"seconds", seconds},
                                {"best", sorted.front()},
                                {"median", sorted[sorted.size() / 2]},
                                {"worst", sorted.back()}}
                     .dump()
              << "\n";
  } catch (const std::exception& e) {
    std::fprintf(stderr, "evaluate_points: %s\n", e.what());
    return 1;
  }
  return 0;
}
