// Pinocchio side of `bench/pinocchio/compare.sh`: times the same algorithms on the same URDF and
// the same state as osif's `model-speed`, with the same method (batches of calls, median and p99
// of the per-call batch means). Built against the PyPI `pin` wheel's headers and libraries.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

template <typename F>
void timeit(const char* name, int batches, int calls, F f) {
  for (int i = 0; i < calls; ++i) f();  // warm up
  std::vector<double> per_call(batches);
  for (int b = 0; b < batches; ++b) {
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < calls; ++i) f();
    auto t1 = std::chrono::steady_clock::now();
    per_call[b] = std::chrono::duration<double, std::nano>(t1 - t0).count() / calls;
  }
  std::sort(per_call.begin(), per_call.end());
  double median = per_call[batches / 2];
  double p99 = per_call[std::min(batches - 1, (int)(0.99 * batches))];
  std::printf("%s %.1f %.1f\n", name, median, p99);
}

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s URDF BATCHES CALLS\n", argv[0]);
    return 2;
  }
  pinocchio::Model model;
  pinocchio::urdf::buildModel(argv[1], model);
  pinocchio::Data data(model);
  const int batches = std::atoi(argv[2]);
  const int calls = std::atoi(argv[3]);
  Eigen::VectorXd q(7), v(7), a(7);
  q << 0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9;
  v << 0.5, -0.4, 0.8, 0.3, -1.1, 0.9, 1.5;
  a << 2.0, -1.0, 3.0, 1.5, -4.0, 6.0, 8.0;
  Eigen::VectorXd tau = pinocchio::rnea(model, data, q, v, a);
  const auto flange = model.getFrameId("panda_link8");
  pinocchio::Data::Matrix6x J(6, model.nv);
  volatile double sink = 0;
  timeit("fk", batches, calls, [&] {
    pinocchio::forwardKinematics(model, data, q);
    pinocchio::updateFramePlacement(model, data, flange);
    sink = data.oMf[flange].translation()[0];
  });
  timeit("fk+jacobian", batches, calls, [&] {
    J.setZero();
    pinocchio::computeFrameJacobian(model, data, q, flange, pinocchio::LOCAL_WORLD_ALIGNED, J);
    sink = J(0, 0);
  });
  timeit("rnea", batches, calls, [&] { sink = pinocchio::rnea(model, data, q, v, a)[0]; });
  timeit("gravity", batches, calls, [&] { sink = pinocchio::computeGeneralizedGravity(model, data, q)[0]; });
  timeit("crba", batches, calls, [&] { sink = pinocchio::crba(model, data, q)(0, 0); });
  timeit("aba", batches, calls, [&] { sink = pinocchio::aba(model, data, q, v, tau)[0]; });
  return 0;
}
