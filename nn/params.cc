#include "nn/params.h"

#include <cmath>
#include <cstring>
#include <sstream>

#include "nn/parallel.h"

namespace mcil::nn {

namespace {
uint64_t splitmix64(uint64_t& x) {
  uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
uint64_t fnv1a64(const std::string& s) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char ch : s) h = (h ^ ch) * 0x100000001b3ull;
  return h;
}
constexpr size_t kAlign = 16;  // elements
}  // namespace

// ---- Rng ----
void Rng::seed_(uint64_t seed) {
  uint64_t x = seed;
  for (auto& w : s_) w = splitmix64(x);
  have_cached_ = false;
}

uint64_t Rng::next_u64() {
  // xoshiro256**
  uint64_t r = rotl(s_[1] * 5, 7) * 9;
  uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = rotl(s_[3], 45);
  return r;
}

double Rng::uniform() {
  // 53 random bits, shifted by half an ulp so the result is in (0,1).
  return (static_cast<double>(next_u64() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

double Rng::normal() {
  if (have_cached_) {
    have_cached_ = false;
    return cached_;
  }
  double u1 = uniform(), u2 = uniform();
  double r = std::sqrt(-2.0 * std::log(u1));
  double a = 2.0 * M_PI * u2;
  cached_ = r * std::sin(a);
  have_cached_ = true;
  return r * std::cos(a);
}

template <class T>
void Rng::fill_uniform(T* x, size_t n, double lo, double hi) {
  for (size_t i = 0; i < n; i++) x[i] = static_cast<T>(lo + (hi - lo) * uniform());
}
template <class T>
void Rng::fill_normal(T* x, size_t n, double mean, double std) {
  for (size_t i = 0; i < n; i++) x[i] = static_cast<T>(mean + std * normal());
}
template void Rng::fill_uniform<float>(float*, size_t, double, double);
template void Rng::fill_uniform<double>(double*, size_t, double, double);
template void Rng::fill_normal<float>(float*, size_t, double, double);
template void Rng::fill_normal<double>(double*, size_t, double, double);

std::vector<uint64_t> Rng::state() const {
  uint64_t bits;
  std::memcpy(&bits, &cached_, sizeof bits);
  return {s_[0], s_[1], s_[2], s_[3], have_cached_ ? 1ull : 0ull, bits};
}

void Rng::set_state(const std::vector<uint64_t>& s) {
  if (s.size() != 6) throw std::invalid_argument("Rng::set_state: expected 6 words, got " + std::to_string(s.size()));
  for (int i = 0; i < 4; i++) s_[i] = s[i];
  have_cached_ = s[4] != 0;
  std::memcpy(&cached_, &s[5], sizeof cached_);
}

Init Init::fan_in(int64_t fan_in) {
  if (fan_in <= 0) throw std::invalid_argument("Init::fan_in: fan_in must be positive");
  return uniform(1.0 / std::sqrt(static_cast<double>(fan_in)));
}

// ---- ParamsT ----
template <class T>
int ParamsT<T>::add(const std::string& name, std::vector<int64_t> shape, Init init) {
  if (allocated_) throw std::invalid_argument("Params::add(\"" + name + "\") after allocate()");
  if (name.empty()) throw std::invalid_argument("Params::add: empty tensor name");
  if (by_name_.count(name)) throw std::invalid_argument("Params::add: duplicate tensor \"" + name + "\"");
  if (shape.empty()) throw std::invalid_argument("Params::add(\"" + name + "\"): empty shape");
  size_t n = 1;
  for (int64_t s : shape) {
    if (s <= 0)
      throw std::invalid_argument("Params::add(\"" + name + "\"): dimension " + std::to_string(s) + " is not positive");
    n *= static_cast<size_t>(s);
  }
  TensorInfo t;
  t.name = name;
  t.shape = std::move(shape);
  t.offset = (end_ + kAlign - 1) / kAlign * kAlign;
  t.size = n;
  t.init = init;
  end_ = t.offset + n;
  tensors_.push_back(std::move(t));
  by_name_[name] = static_cast<int>(tensors_.size()) - 1;
  return static_cast<int>(tensors_.size()) - 1;
}

template <class T>
void ParamsT<T>::allocate() {
  if (allocated_) throw std::invalid_argument("Params::allocate() called twice");
  size_t n = (end_ + kAlign - 1) / kAlign * kAlign;
  values_.assign(n, T(0));
  grads_.assign(n, T(0));
  allocated_ = true;
}

template <class T>
void ParamsT<T>::init(uint64_t seed) {
  if (!allocated_) throw std::invalid_argument("Params::init() before allocate()");
  for (const auto& t : tensors_) {
    T* x = values_.data() + t.offset;
    Rng rng(seed ^ fnv1a64(t.name));
    switch (t.init.kind) {
      case Init::kZeros:
        std::fill(x, x + t.size, T(0));
        break;
      case Init::kConst:
        std::fill(x, x + t.size, static_cast<T>(t.init.a));
        break;
      case Init::kUniform:
        rng.fill_uniform(x, t.size, -t.init.a, t.init.a);
        break;
      case Init::kNormal:
        rng.fill_normal(x, t.size, 0.0, t.init.a);
        break;
    }
  }
}

template <class T>
void ParamsT<T>::zero_grad() {
  std::fill(grads_.begin(), grads_.end(), T(0));
}

template <class T>
int ParamsT<T>::find(const std::string& name) const {
  auto it = by_name_.find(name);
  return it == by_name_.end() ? -1 : it->second;
}

template <class T>
int ParamsT<T>::id(const std::string& name) const {
  int i = find(name);
  if (i < 0) throw std::out_of_range("Params: no tensor named \"" + name + "\"");
  return i;
}

template <class T>
size_t ParamsT<T>::num_elements() const {
  size_t n = 0;
  for (const auto& t : tensors_) n += t.size;
  return n;
}

template <class T>
std::string ParamsT<T>::summary() const {
  std::ostringstream os;
  os << tensors_.size() << " tensors, " << num_elements() << " parameters";
  return os.str();
}

template class ParamsT<float>;
template class ParamsT<double>;

// ---- clipping ----
template <class T>
double grad_norm(const T* g, size_t n) {
  double s = 0;
  if (go_parallel(n > (1u << 16))) {  // no OpenMP region when serial (nn/parallel.h)
#pragma omp parallel for reduction(+ : s)
    for (size_t i = 0; i < n; i++) s += double(g[i]) * double(g[i]);
  } else {
    for (size_t i = 0; i < n; i++) s += double(g[i]) * double(g[i]);
  }
  return std::sqrt(s);
}

template <class T>
double clip_grad_norm(T* g, size_t n, double max_norm) {
  double norm = grad_norm(g, n);
  if (max_norm > 0) {
    double coef = max_norm / (norm + 1e-6);
    if (coef < 1) {
      T c = static_cast<T>(coef);
      parallel_for(n > (1u << 16), n, [&](size_t i) { g[i] *= c; });
    }
  }
  return norm;
}
template double grad_norm<float>(const float*, size_t);
template double grad_norm<double>(const double*, size_t);
template double clip_grad_norm<float>(float*, size_t, double);
template double clip_grad_norm<double>(double*, size_t, double);

// ---- Adam ----
template <class T>
void AdamT<T>::step(T* p, const T* g) {
  t_++;
  const double b1 = cfg_.beta1, b2 = cfg_.beta2;
  const double bc1 = 1.0 - std::pow(b1, double(t_));
  const double bc2 = 1.0 - std::pow(b2, double(t_));
  // as torch: p -= (lr / bc1) * m / (sqrt(v) / sqrt(bc2) + eps)
  const T step_size = static_cast<T>(cfg_.lr / bc1);
  const T inv_sqrt_bc2 = static_cast<T>(1.0 / std::sqrt(bc2));
  const T tb1 = static_cast<T>(b1), tb2 = static_cast<T>(b2), eps = static_cast<T>(cfg_.eps);
  T* m = m_.data();
  T* v = v_.data();
  const size_t n = m_.size();
  parallel_for(n > (1u << 16), n, [&](size_t i) {
    T gi = g[i];
    m[i] = tb1 * m[i] + (T(1) - tb1) * gi;
    v[i] = tb2 * v[i] + (T(1) - tb2) * gi * gi;
    p[i] -= step_size * m[i] / (std::sqrt(v[i]) * inv_sqrt_bc2 + eps);
  });
}
template class AdamT<float>;
template class AdamT<double>;

}  // namespace mcil::nn
