#include "learner/publish.h"

#include <chrono>

#include "common/checksum.h"
#include "common/log.h"

namespace mcil::learner {

uint64_t param_layout_hash(const nn::Params& p) {
  std::string s = std::to_string(p.size());
  for (const auto& t : p.tensors()) {
    s += ";" + t.name + ":" + std::to_string(t.offset);
    for (int64_t d : t.shape) s += "x" + std::to_string(d);
  }
  return crc32(s.data(), s.size()) | (uint64_t(p.size()) << 32);
}

proto::Metrics make_metrics(const LogPeriod& l, uint64_t params_published) {
  proto::Metrics m;
  m.set_step(l.step);
  m.set_unix_ms(std::chrono::duration_cast<std::chrono::milliseconds>(
                    std::chrono::system_clock::now().time_since_epoch())
                    .count());
  auto add = [&](const std::string& name, double v) {
    auto* mv = m.add_values();
    mv->set_name(name);
    mv->set_value(v);
  };
  add("loss", l.loss);
  for (size_t k = 0; k < l.datasets.size(); ++k) {
    if (k < l.nll.size()) add("nll/" + l.datasets[k], l.nll[k]);
    if (k < l.kl.size()) add("kl/" + l.datasets[k], l.kl[k]);
  }
  add("grad_norm", l.grad_norm);
  add("frames_per_s", l.frames_per_s);
  add("elapsed_s", l.elapsed_s);
  if (l.data_wait_s >= 0) add("data_wait_s", l.data_wait_s);
  add("params_published", double(params_published));
  for (const auto& p : l.peers) *m.add_peers() = p;
  return m;
}

Publisher::Publisher(const proto::Config& cfg, const nn::Params& p)
    : publish_every_(cfg.train().publish_every()),
      layout_(param_layout_hash(p)),
      params_(cfg, "learner-0"),
      telemetry_(cfg, net::Stream::kMetrics, "learner", 0) {}

void Publisher::after_step(int64_t step, const nn::Params& p, bool force) {
  if (step == last_step_) return;
  if (!force && (publish_every_ <= 0 || step % publish_every_ != 0)) return;
  params_.publish(step, layout_, {p.value(), p.size()});
  last_step_ = step;
  ++published_;
  telemetry_.set_status("step " + std::to_string(step) + ", params v" + std::to_string(step));
}

void Publisher::metrics(const LogPeriod& l) { telemetry_.send(make_metrics(l, published_)); }

std::unique_ptr<Publisher> make_publisher(const proto::Config& cfg, const nn::Params& p, int rank) {
  if (rank != 0 || cfg.train().publish_every() <= 0) return nullptr;
  try {
    auto pub = std::make_unique<Publisher>(cfg, p);
    MCIL_LOG(info) << "publishing parameters every " << cfg.train().publish_every() << " steps on "
                   << pub->params_endpoint() << ", metrics to " << cfg.net().metrics_endpoint();
    return pub;
  } catch (const net::KeyError&) {
    throw;  // a key set up wrong stops the learner, naming the file
  } catch (const std::exception& e) {
    MCIL_LOG(warn) << "not publishing parameters or metrics: " << e.what()
                   << " (another learner on that endpoint? set net.params_endpoint, or train.publish_every=0)";
    return nullptr;
  }
}

}  // namespace mcil::learner
