// parameters: named tensors living at offsets in ONE contiguous value buffer and ONE gradient
// buffer (one allreduce, one checkpoint write), deterministic init from a seed, the random
// source used by layers that sample, Adam and global-norm gradient clipping.
//
// usage:
//   nn::Params p;
//   int w = p.add("policy.fc1.w", {OC, C}, nn::Init::fan_in(C));   // register (no memory yet)
//   int b = p.add("policy.fc1.b", {OC}, nn::Init::fan_in(C));
//   p.allocate();            // one buffer for values, one for grads; pointers stable from now on
//   p.init(seed);            // fills values per each tensor's Init (deterministic, per name)
//   float* W = p.value(w); float* dW = p.grad(w);
//   p.zero_grad(); ... backward ... nn::clip_grad_norm(p.grad(), p.size(), 1.0f);
//   nn::Adam opt(p.size()); opt.step(p.value(), p.grad());
#pragma once
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

namespace mcil::nn {

// a small, fast, portable random source (splitmix64 seeding + xoshiro256**). the same seed
// gives the same numbers on every platform (std:: distributions do not), so init and sampling
// are reproducible and the state can be saved in a checkpoint.
class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { seed_(seed); }
  uint64_t next_u64();
  // uniform in the open interval (0, 1): never exactly 0 or 1, so log(u) and log(1-u) are finite.
  double uniform();
  // standard normal (Box-Muller; caches the second value).
  double normal();
  // fills n values: uniform in (lo, hi) / normal(mean, std).
  template <class T>
  void fill_uniform(T* x, size_t n, double lo, double hi);
  template <class T>
  void fill_normal(T* x, size_t n, double mean = 0, double std = 1);
  // state for checkpoints (6 words: 4 xoshiro words, cached-normal flag, its bits).
  std::vector<uint64_t> state() const;
  void set_state(const std::vector<uint64_t>& s);  // throws std::invalid_argument on wrong size

 private:
  void seed_(uint64_t seed);
  uint64_t s_[4];
  bool have_cached_ = false;
  double cached_ = 0;
};

// how a tensor's values are initialised by Params::init.
struct Init {
  enum Kind { kZeros, kConst, kUniform, kNormal };
  Kind kind = kZeros;
  double a = 0;  // kConst: value; kUniform: bound (U(-a, a)); kNormal: std (N(0, a^2))
  static Init zeros() { return {kZeros, 0}; }
  static Init constant(double v) { return {kConst, v}; }
  static Init uniform(double bound) { return {kUniform, bound}; }
  static Init normal(double std) { return {kNormal, std}; }
  // PyTorch's default for nn.Linear / nn.Conv2d weights AND biases, and nn.LSTM (fan_in = H):
  // U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
  static Init fan_in(int64_t fan_in);
};

struct TensorInfo {
  std::string name;
  std::vector<int64_t> shape;  // row-major
  size_t offset = 0;           // into the value / gradient buffers, in elements
  size_t size = 0;             // product of shape
  Init init;
};

// a registry of named tensors in one contiguous buffer of T (float for training, double for
// gradient checks). register everything, then allocate() once; after that no tensor can be added
// and every pointer stays valid for the object's lifetime.
template <class T>
class ParamsT {
 public:
  // registers a tensor; returns its id. throws std::invalid_argument on a duplicate or empty
  // name, a non-positive dimension, or a call after allocate().
  int add(const std::string& name, std::vector<int64_t> shape, Init init = Init::zeros());
  // allocates the value and gradient buffers (zeros). each tensor's offset is aligned to 16
  // elements (64 bytes for float) so every tensor starts on a cache line. call once.
  void allocate();
  bool allocated() const { return allocated_; }
  // fills every value per its Init. tensor i draws from Rng(seed ^ fnv1a64(name)), so a tensor's
  // initial values depend only on (seed, name, shape, init), not on registration order.
  void init(uint64_t seed);
  void zero_grad();

  int count() const { return static_cast<int>(tensors_.size()); }
  const TensorInfo& info(int id) const { return tensors_.at(id); }
  const std::vector<TensorInfo>& tensors() const { return tensors_; }
  int find(const std::string& name) const;  // -1 if absent
  int id(const std::string& name) const;    // throws std::out_of_range naming the tensor

  T* value(int id) { return values_.data() + tensors_[id].offset; }
  const T* value(int id) const { return values_.data() + tensors_[id].offset; }
  T* grad(int id) { return grads_.data() + tensors_[id].offset; }
  const T* grad(int id) const { return grads_.data() + tensors_[id].offset; }

  // the whole buffers (size() elements, including alignment padding, which stays 0).
  T* value() { return values_.data(); }
  const T* value() const { return values_.data(); }
  T* grad() { return grads_.data(); }
  const T* grad() const { return grads_.data(); }
  size_t size() const { return values_.size(); }
  size_t num_elements() const;  // sum of tensor sizes, without padding

  // a short description for logs: "N tensors, M parameters".
  std::string summary() const;

 private:
  std::vector<TensorInfo> tensors_;
  std::unordered_map<std::string, int> by_name_;
  std::vector<T> values_, grads_;
  size_t end_ = 0;
  bool allocated_ = false;
};
using Params = ParamsT<float>;

// scales grad[0..n) so that its global L2 norm is at most max_norm (PyTorch clip_grad_norm_:
// coef = max_norm / (norm + 1e-6), applied only when coef < 1). returns the norm before clipping.
// max_norm <= 0 disables clipping (returns the norm only).
template <class T>
double clip_grad_norm(T* grad, size_t n, double max_norm);
template <class T>
double grad_norm(const T* grad, size_t n);

// Adam exactly as torch.optim.Adam (no weight decay, no amsgrad):
//   t += 1; m = b1 m + (1-b1) g; v = b2 v + (1-b2) g^2
//   p -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)
// moment buffers m and v are each one contiguous buffer the size of the parameter buffer.
struct AdamConfig {
  double lr = 2e-4;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
};

template <class T>
class AdamT {
 public:
  AdamT() = default;
  explicit AdamT(size_t n, AdamConfig cfg = {}) : cfg_(cfg), m_(n, T(0)), v_(n, T(0)) {}
  // one update of p[0..n) from g[0..n); n must equal size(). OpenMP over the buffer.
  void step(T* p, const T* g);
  void set_lr(double lr) { cfg_.lr = lr; }
  const AdamConfig& config() const { return cfg_; }
  int64_t t() const { return t_; }  // updates done so far
  void set_t(int64_t t) { t_ = t; }
  size_t size() const { return m_.size(); }
  T* m() { return m_.data(); }
  T* v() { return v_.data(); }
  const T* m() const { return m_.data(); }
  const T* v() const { return v_.data(); }

 private:
  AdamConfig cfg_;
  std::vector<T> m_, v_;
  int64_t t_ = 0;
};
using Adam = AdamT<float>;

}  // namespace mcil::nn
