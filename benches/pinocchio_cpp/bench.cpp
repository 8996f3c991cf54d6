// Per-call cost of Pinocchio's C++ kinematics on the humanoid URDF, to compare in the same run
// with `cargo bench -p bimanual-kinematics --bench kinematics`.
//
//     bash benches/pinocchio_cpp/run.sh          (compiles this file and runs it)
//     ./bench URDF [calls_per_repeat] [repeats]
//
// The URDF holds both arms, so Pinocchio's model has 14 DoF (nq = nv = 14, all revolute-Z),
// while bimanual's arm is 7 joints. Whole-model passes (forwardKinematics,
// computeJointJacobiansTimeVariation) walk all 14 joints; computeFrameJacobian walks only the
// 7 joints that support the frame. The "7dof:" lines repeat the measurements on a model
// reduced with buildReducedModel (right arm locked at 0), the same joint count as bimanual.
//
// Configurations: 1024 precomputed, the left arm's 7 joints uniform within their URDF limits
// (right arm at 0), velocities uniform in [-2, 2] rad/s. Each operation is warmed up, then timed
// over `repeats` x `calls_per_repeat` calls (default 5 x 1e6); it prints the mean over all calls
// and the best repeat's mean, in ns per call. Outputs go through a compiler barrier and a
// volatile sink so that nothing is optimised away.

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

namespace pin = pinocchio;

static volatile double g_sink = 0.0;

// Like benchmark::DoNotOptimize: the value (and all memory) must be materialised here.
template<typename T>
static inline void keep(const T & value)
{
  asm volatile("" : : "r,m"(value) : "memory");
}

struct Result
{
  double mean_ns;
  double best_ns;
};

template<typename F>
static Result time_op(F && op, long calls, int repeats)
{
  for (long i = 0; i < calls / 10 + 1000; ++i) // warm-up
    op(i);
  double total = 0.0, best = 1e300;
  long k = 0;
  for (int r = 0; r < repeats; ++r)
  {
    const auto t0 = std::chrono::steady_clock::now();
    for (long i = 0; i < calls; ++i)
      op(k++);
    const auto t1 = std::chrono::steady_clock::now();
    const double ns = std::chrono::duration<double, std::nano>(t1 - t0).count();
    total += ns;
    best = std::min(best, ns / double(calls));
  }
  return {total / double(calls) / double(repeats), best};
}

static void report(const char * name, const Result & r)
{
  std::printf("%-58s %8.1f ns/call  (best repeat %.1f)\n", name, r.mean_ns, r.best_ns);
  std::fflush(stdout);
}

struct Case
{
  pin::Model model;
  pin::Data data;
  pin::FrameIndex fid;
  std::vector<Eigen::VectorXd> qs, vs;
  Eigen::VectorXd zero;
  pin::Data::Matrix6x J, dJ;
};

static void make_inputs(Case & c, const std::vector<pin::JointIndex> & arm, std::mt19937_64 & rng)
{
  const int n = 1024;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  c.qs.assign(n, pin::neutral(c.model));
  c.vs.assign(n, Eigen::VectorXd::Zero(c.model.nv));
  for (int s = 0; s < n; ++s)
    for (pin::JointIndex j : arm)
    {
      const int iq = c.model.joints[j].idx_q(), iv = c.model.joints[j].idx_v();
      const double lo = c.model.lowerPositionLimit[iq], hi = c.model.upperPositionLimit[iq];
      c.qs[s][iq] = lo + (hi - lo) * u01(rng);
      c.vs[s][iv] = -2.0 + 4.0 * u01(rng);
    }
  c.zero = Eigen::VectorXd::Zero(c.model.nv);
  c.J = pin::Data::Matrix6x::Zero(6, c.model.nv);
  c.dJ = pin::Data::Matrix6x::Zero(6, c.model.nv);
  c.data = pin::Data(c.model);
}

static void run_case(Case & c, const char * prefix, long calls, int repeats, bool all)
{
  const pin::Model & model = c.model;
  pin::Data & data = c.data;
  const pin::FrameIndex fid = c.fid;
  const auto & qs = c.qs;
  const auto & vs = c.vs;
  const Eigen::VectorXd & zero = c.zero;
  auto & J = c.J;
  auto & dJ = c.dJ;
  double acc = 0.0;
  auto run = [&](const char * name, auto && op) {
    report((std::string(prefix) + name).c_str(), time_op(op, calls, repeats));
  };

  // (a) tool pose: forwardKinematics over the whole model, then the one frame's placement.
  run("fk: forwardKinematics + updateFramePlacement", [&](long i) {
    pin::forwardKinematics(model, data, qs[i & 1023]);
    const pin::SE3 & M = pin::updateFramePlacement(model, data, fid);
    keep(M);
    acc += M.translation()[0];
  });
  if (all)
    run("fk: framesForwardKinematics (all frames)", [&](long i) {
      pin::framesForwardKinematics(model, data, qs[i & 1023]);
      keep(data.oMf[fid]);
      acc += data.oMf[fid].translation()[0];
    });

  // (b) = (c): in LOCAL_WORLD_ALIGNED, computeFrameJacobian runs the forward kinematics of the
  // frame's supporting joints itself (ForwardKinematicZeroStep) and writes data.oMf[fid], so
  // this one call gives a user both the tool pose and J.
  run("fk+jacobian: computeFrameJacobian (LWA), pose in oMf", [&](long i) {
    pin::computeFrameJacobian(model, data, qs[i & 1023], fid, pin::LOCAL_WORLD_ALIGNED, J);
    keep(J);
    keep(data.oMf[fid]);
    acc += J(0, 0) + data.oMf[fid].translation()[0];
  });
  if (all)
    run("fk+jacobian: (a) + computeFrameJacobian (redundant FK)", [&](long i) {
      const auto & q = qs[i & 1023];
      pin::forwardKinematics(model, data, q);
      const pin::SE3 & M = pin::updateFramePlacement(model, data, fid);
      keep(M);
      pin::computeFrameJacobian(model, data, q, fid, pin::LOCAL_WORLD_ALIGNED, J);
      keep(J);
      acc += J(0, 0) + M.translation()[0];
    });

  // (d) J̇q̇: the frame's classical acceleration with q̈ = 0.
  run("bias_acc: forwardKinematics(q,v,0) + getFrameClassicalAcceleration", [&](long i) {
    const int s = int(i & 1023);
    pin::forwardKinematics(model, data, qs[s], vs[s], zero);
    const pin::Motion a =
      pin::getFrameClassicalAcceleration(model, data, fid, pin::LOCAL_WORLD_ALIGNED);
    keep(a);
    acc += a.linear()[0];
  });

  // (e) J̇: all joint Jacobians and their time variation, then the frame's J̇ (LWA).
  run("jdot: computeJointJacobiansTimeVariation + getFrameJacobianTimeVariation", [&](long i) {
    const int s = int(i & 1023);
    pin::computeJointJacobiansTimeVariation(model, data, qs[s], vs[s]);
    pin::getFrameJacobianTimeVariation(model, data, fid, pin::LOCAL_WORLD_ALIGNED, dJ);
    keep(dJ);
    acc += dJ(0, 0);
  });
  // (e') what bimanual's jacobian_dot_into returns: J, J̇ and the pose (in oMf).
  run("jdot+J: (e) + getFrameJacobian (LWA)", [&](long i) {
    const int s = int(i & 1023);
    pin::computeJointJacobiansTimeVariation(model, data, qs[s], vs[s]);
    pin::getFrameJacobianTimeVariation(model, data, fid, pin::LOCAL_WORLD_ALIGNED, dJ);
    pin::getFrameJacobian(model, data, fid, pin::LOCAL_WORLD_ALIGNED, J);
    keep(dJ);
    keep(J);
    acc += dJ(0, 0) + J(0, 0);
  });
  g_sink = g_sink + acc;
}

int main(int argc, char ** argv)
{
  if (argc < 2)
  {
    std::fprintf(stderr, "usage: %s URDF [calls_per_repeat] [repeats]\n", argv[0]);
    return 2;
  }
  const long calls = argc > 2 ? std::atol(argv[2]) : 1000000L;
  const int repeats = argc > 3 ? std::atoi(argv[3]) : 5;

  Case full;
  pin::urdf::buildModel(std::string(argv[1]), full.model);
  if (!full.model.existFrame("left_tool"))
  {
    std::fprintf(stderr, "no frame 'left_tool' in %s\n", argv[1]);
    return 1;
  }
  full.fid = full.model.getFrameId("left_tool");
  std::vector<pin::JointIndex> left, right;
  for (pin::JointIndex j = 1; j < (pin::JointIndex)full.model.njoints; ++j)
  {
    const std::string & n = full.model.names[j];
    if (n.rfind("left_", 0) == 0)
      left.push_back(j);
    else if (n.rfind("right_", 0) == 0)
      right.push_back(j);
  }
  std::mt19937_64 rng(1);
  make_inputs(full, left, rng);

  Case red;
  red.model = pin::buildReducedModel(full.model, right, pin::neutral(full.model));
  red.fid = red.model.getFrameId("left_tool");
  std::vector<pin::JointIndex> red_left;
  for (pin::JointIndex j = 1; j < (pin::JointIndex)red.model.njoints; ++j)
    red_left.push_back(j);
  make_inputs(red, red_left, rng);

  std::printf(
    "# Pinocchio %s C++ on %s\n# full model: nq=%d nv=%d (both arms), %d frames; 'left_tool' "
    "frame %zu on joint %s, %zu supporting joints\n",
    PINOCCHIO_VERSION, argv[1], full.model.nq, full.model.nv, full.model.nframes, full.fid,
    full.model.names[full.model.frames[full.fid].parentJoint].c_str(),
    full.model.supports[full.model.frames[full.fid].parentJoint].size() - 1);
  std::printf("# reduced model: nq=%d nv=%d (left arm only)\n", red.model.nq, red.model.nv);
#ifdef PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
  std::printf("# algorithms: explicit instantiations from libpinocchio_default.so (wheel build)\n");
#else
  std::printf("# algorithms: header templates compiled into this binary\n");
#endif

  // Sanity check printed for comparison with bimanual (same q for both models).
  {
    Eigen::VectorXd q = full.qs[0];
    pin::framesForwardKinematics(full.model, full.data, q);
    pin::computeFrameJacobian(
      full.model, full.data, q, full.fid, pin::LOCAL_WORLD_ALIGNED, full.J);
    Eigen::VectorXd qr(red.model.nq);
    for (std::size_t k = 0; k < left.size(); ++k)
      qr[(Eigen::Index)k] = q[full.model.joints[left[k]].idx_q()];
    pin::framesForwardKinematics(red.model, red.data, qr);
    std::printf(
      "# check q0 = [%.6f %.6f %.6f %.6f %.6f %.6f %.6f] -> left_tool p = [%.9f %.9f %.9f] "
      "(7dof model: [%.9f %.9f %.9f]), |J|_F = %.9f\n",
      q[0], q[1], q[2], q[3], q[4], q[5], q[6], full.data.oMf[full.fid].translation()[0],
      full.data.oMf[full.fid].translation()[1], full.data.oMf[full.fid].translation()[2],
      red.data.oMf[red.fid].translation()[0], red.data.oMf[red.fid].translation()[1],
      red.data.oMf[red.fid].translation()[2], full.J.norm());
  }
  std::printf("# %d repeats x %ld calls per operation, after warm-up\n", repeats, calls);

  run_case(full, "", calls, repeats, true);
  run_case(red, "7dof: ", calls, repeats, false);
  std::printf("# sink %g\n", (double)g_sink);
  return 0;
}
