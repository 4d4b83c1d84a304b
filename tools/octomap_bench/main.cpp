// Times OctoMap's insertPointCloud on a gazegrasp points.ply (cross-check only).
#include <octomap/octomap.h>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

static double cpu_ms() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

int main(int argc, char** argv) {
  if (argc < 3) { std::cerr << "usage: octobench points.ply resolution [runs]\n"; return 2; }
  std::ifstream f(argv[1], std::ios::binary);
  std::string line; size_t n = 0; double ox = 0, oy = 0, oz = 0;
  while (std::getline(f, line)) {
    if (line.rfind("comment sensor_origin", 0) == 0) {
      std::istringstream s(line.substr(22)); s >> ox >> oy >> oz;
    } else if (line.rfind("element vertex", 0) == 0) {
      n = std::stoul(line.substr(15));
    } else if (line == "end_header") break;
  }
  std::vector<float> xyz(3 * n);
  f.read(reinterpret_cast<char*>(xyz.data()), 12 * n);
  octomap::Pointcloud cloud;
  for (size_t i = 0; i < n; ++i) cloud.push_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  int runs = argc > 3 ? atoi(argv[3]) : 3;
  for (int r = 0; r < runs; ++r) {
    octomap::OcTree tree(atof(argv[2]));
    double c0 = cpu_ms();
    auto w0 = std::chrono::steady_clock::now();
    tree.insertPointCloud(cloud, octomap::point3d(ox, oy, oz));
    double c1 = cpu_ms();
    auto w1 = std::chrono::steady_clock::now();
    printf("{\"run\":%d,\"points\":%zu,\"cpu_ms\":%.1f,\"wall_ms\":%.1f,\"memory_usage\":%zu,\"leaves\":%zu,\"nodes\":%zu}\n", r, n,
           c1 - c0, std::chrono::duration<double, std::milli>(w1 - w0).count(),
           tree.memoryUsage(), tree.getNumLeafNodes(), tree.size());
    fflush(stdout);
  }
}
