// Pinocchio's ABA and CRBA called from compiled code: the engine's step calls them from its
// numba kernels (quadmanip/engine/native_step.py) without a Python call per vehicle.
//
// The models are rebuilt here, number for number, from the Python `pin.Model`s of the run
// (quadmanip/engine/native/__init__.py: `model_handle`): the joints of a quadmanip vehicle
// (free flyer or spherical root, revolute arm joints), their placements, the bodies'
// inertias, gravity and armature. The algorithms are Pinocchio's own (`pinocchio::aba`,
// `pinocchio::crba`, local convention, as `pin.aba` and `pin.crba` call them), compiled from
// the headers of the Pinocchio release the package was built against; the loader uses this
// library only when that release is the one `import pinocchio` gives (`qm_pinocchio_version`),
// and the test suite checks the results against `pin.aba` / `pin.crba` to the last bit.
//
// Every function takes addresses as integers (std::intptr_t): numba passes `array.ctypes.data`.
// Computing calls may run in several threads at once (the engine's shards), each with its own
// data slots; adding a model may happen while others compute.
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

namespace qm {

// The joints a quadmanip model uses (and the mimic joint, which Pinocchio's model code
// names): a smaller variant than Pinocchio's default collection, the same joint code.
template<typename _Scalar, int _Options>
struct JointCollectionTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
  typedef pinocchio::JointModelSphericalTpl<Scalar, Options> JointModelSpherical;
  typedef pinocchio::JointModelFreeFlyerTpl<Scalar, Options> JointModelFreeFlyer;
  typedef pinocchio::JointModelMimicTpl<Scalar, Options, qm::JointCollectionTpl> JointModelMimic;
  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ, JointModelFreeFlyer,
                         JointModelRevoluteUnaligned, JointModelSpherical,
                         boost::recursive_wrapper<JointModelMimic>> JointModelVariant;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options> JointDataRevoluteUnaligned;
  typedef pinocchio::JointDataSphericalTpl<Scalar, Options> JointDataSpherical;
  typedef pinocchio::JointDataFreeFlyerTpl<Scalar, Options> JointDataFreeFlyer;
  typedef pinocchio::JointDataMimicTpl<Scalar, Options, qm::JointCollectionTpl> JointDataMimic;
  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ, JointDataFreeFlyer,
                         JointDataRevoluteUnaligned, JointDataSpherical,
                         boost::recursive_wrapper<JointDataMimic>> JointDataVariant;
};
typedef pinocchio::ModelTpl<double, 0, JointCollectionTpl> Model;
typedef pinocchio::DataTpl<double, 0, JointCollectionTpl> Data;

struct Entry {
  Model model;
  std::vector<std::unique_ptr<Data>> data;  // one per thread
};

// The models: a fixed table, so that a model added from Python while other threads compute
// with the ones before it never moves them; `count` is published after the entry is complete.
constexpr std::int64_t kCapacity = 1 << 16;
std::unique_ptr<Entry> registry[kCapacity];
std::atomic<std::int64_t> count{0};
std::int64_t n_data = 1;  // data per model: changed only while nothing computes

template<typename T> inline T* at(std::intptr_t address) { return reinterpret_cast<T*>(address); }

inline void aba_one(Entry& e, Data& data, const double* q, const double* v, const double* tau,
                    double* a) {
  Eigen::Map<const Eigen::VectorXd> Q(q, e.model.nq), V(v, e.model.nv), T(tau, e.model.nv);
  pinocchio::aba(e.model, data, Q, V, T, pinocchio::Convention::LOCAL);
  Eigen::Map<Eigen::VectorXd>(a, e.model.nv) = data.ddq;
}

// ABA with external forces: njoints rows of 6 (force [N], then moment [N m], each joint's
// LOCAL frame, as pin.aba's fext).
inline void aba_fext_one(Entry& e, Data& data, const double* q, const double* v,
                         const double* tau, const double* fext_rows, double* a) {
  Eigen::Map<const Eigen::VectorXd> Q(q, e.model.nq), V(v, e.model.nv), T(tau, e.model.nv);
  PINOCCHIO_ALIGNED_STD_VECTOR(pinocchio::Force) fext(e.model.njoints, pinocchio::Force::Zero());
  for (int j = 0; j < e.model.njoints; ++j) {
    const double* r = fext_rows + 6 * j;
    fext[j] = pinocchio::Force(Eigen::Vector3d(r[0], r[1], r[2]), Eigen::Vector3d(r[3], r[4], r[5]));
  }
  pinocchio::aba(e.model, data, Q, V, T, fext, pinocchio::Convention::LOCAL);
  Eigen::Map<Eigen::VectorXd>(a, e.model.nv) = data.ddq;
}

inline void crba_one(Entry& e, Data& data, const double* q, double* m) {
  Eigen::Map<const Eigen::VectorXd> Q(q, e.model.nq);
  pinocchio::crba(e.model, data, Q, pinocchio::Convention::LOCAL);
  // the lower triangle from the upper one, as pin.crba returns it
  data.M.triangularView<Eigen::StrictlyLower>() =
      data.M.transpose().triangularView<Eigen::StrictlyLower>();
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      m, e.model.nv, e.model.nv) = data.M;
}

// Run body(d, begin, end) over [0, count) in n_threads contiguous chunks, the chunk of thread t
// with the models' data d = slot + t (slot: the caller's first data; two callers that run at
// the same time use slots that do not overlap); one chunk on the calling thread.
template<typename Body>
void chunks(std::int64_t count, std::int64_t n_threads, std::int64_t min_parallel,
            std::int64_t slot, Body body) {
  if (slot < 0) slot = 0;
  if (slot >= n_data) slot = n_data - 1;
  if (n_threads > n_data - slot) n_threads = n_data - slot;
  if (n_threads <= 1 || count < min_parallel) { body(slot, 0, count); return; }
  std::vector<std::thread> workers;
  const std::int64_t size = (count + n_threads - 1) / n_threads;
  for (std::int64_t t = 1; t < n_threads; ++t) {
    const std::int64_t b = t * size, e = std::min(count, b + size);
    if (b < e) workers.emplace_back(body, slot + t, b, e);
  }
  body(slot, 0, std::min(count, size));
  for (auto& w : workers) w.join();
}

}  // namespace qm

extern "C" {

// PINOCCHIO_MAJOR_VERSION * 10000 + MINOR * 100 + PATCH of the headers compiled here.
std::int64_t qm_pinocchio_version() {
  return PINOCCHIO_MAJOR_VERSION * 10000 + PINOCCHIO_MINOR_VERSION * 100 + PINOCCHIO_PATCH_VERSION;
}

// A model from its joints 1..njoints-1 (joint 0 is the universe): parent, type (0 free flyer,
// 1 spherical, 2 RX, 3 RY, 4 RZ, 5 revolute about `axes[3 i : 3 i + 3]`), placement (12 per
// joint: the rotation row by row, then the translation [m]), the body inertia appended to it
// (10 per joint: mass [kg], centre of mass [m], rotational inertia about it xx xy yy xz yz zz
// [kg m^2]); gravity (6: linear [m/s^2], angular); armature (nv) [kg m^2].
// Returns the handle, or -1 for a joint type it does not know, -2 when the model's nq / nv
// differ from the expected ones.
std::int64_t qm_model_new(std::int64_t njoints, std::intptr_t parents_, std::intptr_t types_,
                          std::intptr_t axes_, std::intptr_t placements_, std::intptr_t inertias_,
                          std::intptr_t gravity_, std::intptr_t armature_, std::int64_t nq,
                          std::int64_t nv) {
  using namespace pinocchio;
  const std::int64_t* parents = qm::at<const std::int64_t>(parents_);
  const std::int64_t* types = qm::at<const std::int64_t>(types_);
  const double* axes = qm::at<const double>(axes_);
  const double* placements = qm::at<const double>(placements_);
  const double* inertias = qm::at<const double>(inertias_);
  const double* gravity = qm::at<const double>(gravity_);
  const double* armature = qm::at<const double>(armature_);
  auto e = std::make_unique<qm::Entry>();
  qm::Model& m = e->model;
  for (std::int64_t i = 1; i < njoints; ++i) {
    const double* P = placements + 12 * i;
    Eigen::Matrix3d R;
    R << P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8];
    const SE3 M(R, Eigen::Vector3d(P[9], P[10], P[11]));
    const JointIndex parent = static_cast<JointIndex>(parents[i]);
    const std::string name = "joint_" + std::to_string(i);
    JointIndex id;
    switch (types[i]) {
      case 0: id = m.addJoint(parent, JointModelFreeFlyer(), M, name); break;
      case 1: id = m.addJoint(parent, JointModelSpherical(), M, name); break;
      case 2: id = m.addJoint(parent, JointModelRX(), M, name); break;
      case 3: id = m.addJoint(parent, JointModelRY(), M, name); break;
      case 4: id = m.addJoint(parent, JointModelRZ(), M, name); break;
      case 5: {
        const double* a = axes + 3 * i;
        id = m.addJoint(parent, JointModelRevoluteUnaligned(Eigen::Vector3d(a[0], a[1], a[2])),
                        M, name);
        break;
      }
      default: return -1;
    }
    const double* I = inertias + 10 * i;
    const Symmetric3 S(I[4], I[5], I[6], I[7], I[8], I[9]);
    m.appendBodyToJoint(id, Inertia(I[0], Eigen::Vector3d(I[1], I[2], I[3]), S),
                        SE3::Identity());
  }
  if (m.nq != nq || m.nv != nv) return -2;
  m.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
  m.gravity.angular(Eigen::Vector3d(gravity[3], gravity[4], gravity[5]));
  for (std::int64_t k = 0; k < m.nv; ++k) m.armature[k] = armature[k];
  for (std::int64_t t = 0; t < qm::n_data; ++t) e->data.push_back(std::make_unique<qm::Data>(m));
  const std::int64_t handle = qm::count.load();
  if (handle >= qm::kCapacity) return -3;
  qm::registry[handle] = std::move(e);
  qm::count.store(handle + 1);
  return handle;
}

// One Pinocchio data per thread for up to `n_threads` threads at once (every model, now and
// later); to be called while nothing computes.
void qm_reserve_threads(std::int64_t n_threads) {
  if (n_threads <= qm::n_data) return;
  for (std::int64_t h = 0; h < qm::count.load(); ++h)
    for (std::int64_t t = qm::n_data; t < n_threads; ++t)
      qm::registry[h]->data.push_back(std::make_unique<qm::Data>(qm::registry[h]->model));
  qm::n_data = n_threads;
}

// ABA of `count` columns: column j of model handles[j], q at q + j q_stride, v, tau and the
// acceleration out at v + j v_stride, ... (doubles), in up to n_threads threads when count >=
// min_parallel, with the models' data slot, slot + 1, ... (see `chunks`).
//
// With `pushed_` not 0 (an int64 per column), a column j with pushed[j] != 0 takes the external
// forces at fext + j fext_stride (doubles: its model's njoints rows of 6, see `aba_fext_one`).
void qm_aba_columns(std::int64_t count, std::intptr_t handles_, std::intptr_t q_,
                    std::int64_t q_stride, std::intptr_t v_, std::intptr_t tau_, std::intptr_t a_,
                    std::int64_t v_stride, std::int64_t n_threads, std::int64_t min_parallel,
                    std::int64_t slot, std::intptr_t pushed_, std::intptr_t fext_,
                    std::int64_t fext_stride) {
  const std::int64_t* handles = qm::at<const std::int64_t>(handles_);
  const double* q = qm::at<const double>(q_);
  const double* v = qm::at<const double>(v_);
  const double* tau = qm::at<const double>(tau_);
  double* a = qm::at<double>(a_);
  const std::int64_t* pushed = qm::at<const std::int64_t>(pushed_);
  const double* fext = qm::at<const double>(fext_);
  qm::chunks(count, n_threads, min_parallel, slot,
             [=](std::int64_t t, std::int64_t b, std::int64_t e) {
    for (std::int64_t j = b; j < e; ++j) {
      qm::Entry& entry = *qm::registry[handles[j]];
      if (pushed != nullptr && pushed[j] != 0)
        qm::aba_fext_one(entry, *entry.data[t], q + j * q_stride, v + j * v_stride,
                         tau + j * v_stride, fext + j * fext_stride, a + j * v_stride);
      else
        qm::aba_one(entry, *entry.data[t], q + j * q_stride, v + j * v_stride,
                    tau + j * v_stride, a + j * v_stride);
    }
  });
}

// The world placements of the joints of model `handle` at q (forward kinematics, data slot
// `slot`): njoints 4 x 4 homogeneous matrices, row by row, at out.
void qm_placements(std::int64_t handle, std::int64_t slot, std::intptr_t q_, std::intptr_t out_) {
  qm::Entry& e = *qm::registry[handle];
  qm::Data& data = *e.data[slot];
  Eigen::Map<const Eigen::VectorXd> Q(qm::at<const double>(q_), e.model.nq);
  pinocchio::forwardKinematics(e.model, data, Q);
  double* out = qm::at<double>(out_);
  for (int j = 0; j < e.model.njoints; ++j)
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(out + 16 * j) =
        data.oMi[j].toHomogeneousMatrix();
}

// The model's number of joints (the universe included).
std::int64_t qm_njoints(std::int64_t handle) { return qm::registry[handle]->model.njoints; }

// CRBA of the vehicles rows[0..count): vehicle n's q at q + n q_stride, its inertia matrices
// with models h0[n] and h1[n] out at m0 + n m_stride and m1 + n m_stride (row-major nv x nv);
// threads and data slots as `qm_aba_columns`.
void qm_crba_rows(std::int64_t count, std::intptr_t rows_, std::intptr_t h0_, std::intptr_t h1_,
                  std::intptr_t q_, std::int64_t q_stride, std::intptr_t m0_, std::intptr_t m1_,
                  std::int64_t m_stride, std::int64_t n_threads, std::int64_t min_parallel,
                  std::int64_t slot) {
  const std::int64_t* rows = qm::at<const std::int64_t>(rows_);
  const std::int64_t* h0 = qm::at<const std::int64_t>(h0_);
  const std::int64_t* h1 = qm::at<const std::int64_t>(h1_);
  const double* q = qm::at<const double>(q_);
  double* m0 = qm::at<double>(m0_);
  double* m1 = qm::at<double>(m1_);
  qm::chunks(count, n_threads, min_parallel, slot,
             [=](std::int64_t t, std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const std::int64_t n = rows[i];
      qm::Entry& e0 = *qm::registry[h0[n]];
      qm::Entry& e1 = *qm::registry[h1[n]];
      crba_one(e0, *e0.data[t], q + n * q_stride, m0 + n * m_stride);
      crba_one(e1, *e1.data[t], q + n * q_stride, m1 + n * m_stride);
    }
  });
}

}  // extern "C"
