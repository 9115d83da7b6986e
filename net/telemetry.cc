#include "net/telemetry.h"

#include <unistd.h>

#include <algorithm>

#include "net/socket_util.h"
#include "proto/config.h"

namespace mcil::net {

namespace {
const std::string& stream_endpoint(const proto::Config& cfg, Stream s) {
  return s == Stream::kMetrics ? cfg.net().metrics_endpoint() : cfg.net().results_endpoint();
}
}  // namespace

TelemetryPublisher::TelemetryPublisher(const proto::Config& cfg, Stream stream, std::string role, uint32_t id,
                                       std::string endpoint)
    : cfg_(cfg),
      role_(std::move(role)),
      name_(role_ + "-" + std::to_string(id)),
      endpoint_(endpoint.empty() ? stream_endpoint(cfg, stream) : std::move(endpoint)),
      id_(id),
      pub_(ctx_, zmq::socket_type::pub) {
  header_.config_hash = config_hash(cfg);
  header_.sender = name_;
  set_common_options(pub_, cfg.net());
  pub_.set(zmq::sockopt::sndhwm, 1000);
  // the learner's key on the metrics socket, an evaluator's on the results socket
  curve_client(pub_, cfg.net(), stream == Stream::kMetrics ? Channel::kMetrics : Channel::kResults);
  connect_or_throw(pub_, endpoint_, "telemetry publisher");
  beat_ = std::thread([this] { beat_loop(); });
}

TelemetryPublisher::~TelemetryPublisher() {
  stop_ = true;
  if (beat_.joinable()) beat_.join();
}

void TelemetryPublisher::send(const proto::Metrics& m) {
  std::unique_lock lock(mu_);
  zmq::message_t msg = make_message(header_, proto::METRICS, m);
  if (pub_.send(msg, zmq::send_flags::dontwait)) ++sent_;
}

void TelemetryPublisher::send(const proto::EvalResult& r) {
  std::unique_lock lock(mu_);
  zmq::message_t msg = make_message(header_, proto::EVAL_RESULT, r);
  if (pub_.send(msg, zmq::send_flags::dontwait)) ++sent_;
}

void TelemetryPublisher::set_status(std::string status) {
  std::unique_lock lock(mu_);
  status_ = std::move(status);
}

void TelemetryPublisher::beat_loop() {
  // the heartbeat shares the socket under mu_ (sockets are not thread-safe); a tick is 20 ms so
  // destruction is prompt.
  const auto period = std::chrono::milliseconds(cfg_.net().heartbeat_ms());
  auto next = std::chrono::steady_clock::now();
  bool hello = true;
  while (!stop_) {
    if (std::chrono::steady_clock::now() >= next) {
      next += period;
      std::unique_lock lock(mu_);
      zmq::message_t msg;
      if (hello) {
        proto::Hello h;
        h.set_role(role_);
        h.set_id(id_);
        h.set_pid(getpid());
        h.set_host(host_name());
        h.set_started_unix_ms(unix_ms());
        h.set_nonce(process_nonce());
        msg = make_message(header_, proto::HELLO, h);
        hello = false;
      } else {
        proto::Heartbeat hb;
        hb.set_role(role_);
        hb.set_id(id_);
        hb.set_unix_ms(unix_ms());
        hb.set_status(status_);
        hb.set_sent(sent_.load());
        hb.set_nonce(process_nonce());
        msg = make_message(header_, proto::HEARTBEAT, hb);
      }
      (void)pub_.send(msg, zmq::send_flags::dontwait);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

TelemetryCollector::TelemetryCollector(const proto::Config& cfg, std::string metrics_endpoint,
                                       std::string results_endpoint)
    : hash_(config_hash(cfg)),
      curve_(ctx_, cfg.net(), {Channel::kMetrics, Channel::kResults}),
      metrics_(ctx_, zmq::socket_type::sub),
      results_(ctx_, zmq::socket_type::sub),
      drops_("telemetry collector"),
      health_(cfg.net().peer_timeout_ms()) {
  // one socket per stream, so that each admits its own client role (the learner's key for
  // metrics, evaluator keys for results) and takes only its own kind.
  for (auto* s : {&metrics_, &results_}) {
    set_common_options(*s, cfg.net());
    // only control messages come here (net/README.md "Limits")
    s->set(zmq::sockopt::maxmsgsize, zmq_max_message(kMaxControlBytes));
    s->set(zmq::sockopt::subscribe, "");
  }
  curve_.apply(metrics_, Channel::kMetrics);
  curve_.apply(results_, Channel::kResults);
  bind_or_throw(metrics_, metrics_endpoint.empty() ? cfg.net().metrics_endpoint() : metrics_endpoint,
                "telemetry collector (metrics)");
  bind_or_throw(results_, results_endpoint.empty() ? cfg.net().results_endpoint() : results_endpoint,
                "telemetry collector (results)");
}

TelemetryCollector::~TelemetryCollector() = default;

namespace {
// cuts a string field taken from the wire to `max` bytes ("..." included).
void cut(std::string* s, size_t max) {
  if (s->size() > max) *s = cut_text(*s, max);
}
}  // namespace

bool TelemetryCollector::accept(const zmq::message_t& m, Stream stream) {
  const char* where = stream == Stream::kMetrics ? "metrics" : "results";
  // every kind these sockets take is a control message: its size is checked before anything is read
  if (m.size() > kMaxControlBytes) {
    drops_.add(Drop::kTooLarge, "a message of " + std::to_string(m.size()) + " bytes on the " + where +
                                    " socket (at most " + std::to_string(kMaxControlBytes) + " bytes)");
    return false;
  }
  EnvelopeView env;
  std::string what;
  Drop d = read_envelope(bytes_of(m), hash_, proto::KIND_UNKNOWN, &env, &what);
  if (d != Drop::kNone) {
    drops_.add(d, what);
    return false;
  }
  t_.kind = static_cast<proto::MessageKind>(env.kind);
  t_.sender = cut_text(env.sender, kMaxNameBytes);
  if (!health_.admit(t_.sender)) {
    drops_.add(Drop::kPeers, "a message from a new sender '" + t_.sender + "' on the " + where + " socket: " +
                                 std::to_string(PeerTable::kMaxPeers) + " senders, all alive, are known already");
    return false;
  }
  const void* p = env.payload.data();
  const int n = static_cast<int>(env.payload.size());
  bool ok = false;
  switch (t_.kind) {
    case proto::METRICS:
    case proto::EVAL_RESULT:
      if ((t_.kind == proto::METRICS) != (stream == Stream::kMetrics)) {
        // metrics only from the learner's socket, results only from the evaluators'
        drops_.add(Drop::kKind, proto::MessageKind_Name(t_.kind) + " from " + t_.sender + " on the " + where +
                                    " socket");
        return false;
      }
      ok = t_.kind == proto::METRICS ? t_.metrics.ParseFromArray(p, n) : t_.result.ParseFromArray(p, n);
      break;
    case proto::HEARTBEAT:
      ok = t_.heartbeat.ParseFromArray(p, n);
      break;
    case proto::HELLO:
      ok = t_.hello.ParseFromArray(p, n);
      break;
    default:
      drops_.add(Drop::kKind, proto::MessageKind_Name(t_.kind) + " from " + t_.sender + " on the " + where +
                                  " socket");
      return false;
  }
  if (!ok) {
    drops_.add(Drop::kPayload, proto::MessageKind_Name(t_.kind) + " from " + t_.sender + " does not parse");
    return false;
  }
  // repeated fields are bounded, strings from the wire cut, before anyone uses them
  const int entries = t_.kind == proto::METRICS ? std::max(t_.metrics.values_size(), t_.metrics.peers_size())
                      : t_.kind == proto::HELLO ? t_.hello.datasets_size()
                                                : 0;
  if (entries > kMaxRepeated) {
    drops_.add(Drop::kShape, proto::MessageKind_Name(t_.kind) + " from " + t_.sender + " with " +
                                 std::to_string(entries) + " entries in a repeated field (at most " +
                                 std::to_string(kMaxRepeated) + ")");
    return false;
  }
  if (t_.kind == proto::METRICS) {
    for (auto& v : *t_.metrics.mutable_values()) cut(v.mutable_name(), kMaxNameBytes);
    for (auto& ps : *t_.metrics.mutable_peers()) {
      cut(ps.mutable_sender(), kMaxNameBytes);
      cut(ps.mutable_role(), kMaxNameBytes);
    }
  } else if (t_.kind == proto::HEARTBEAT) {
    cut(t_.heartbeat.mutable_role(), kMaxNameBytes);
    cut(t_.heartbeat.mutable_status(), kMaxLogBytes);
  } else if (t_.kind == proto::HELLO) {
    cut(t_.hello.mutable_role(), kMaxNameBytes);
    cut(t_.hello.mutable_host(), kMaxNameBytes);
  }
  health_.heard(t_.sender);
  if (t_.kind == proto::HEARTBEAT) health_.describe(t_.sender, t_.heartbeat.role(), t_.heartbeat.id());
  if (t_.kind == proto::HELLO) health_.describe(t_.sender, t_.hello.role(), t_.hello.id());
  return true;
}

const Telemetry* TelemetryCollector::next(int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(std::max(0, timeout_ms));
  zmq::pollitem_t items[2] = {{metrics_.handle(), 0, ZMQ_POLLIN, 0}, {results_.handle(), 0, ZMQ_POLLIN, 0}};
  while (true) {
    for (int k = 0; k < 2; ++k) {
      const int which = (next_socket_ + k) % 2;
      zmq::socket_t& s = which == 0 ? metrics_ : results_;
      zmq::message_t m;
      while (s.recv(m, zmq::recv_flags::dontwait)) {
        if (accept(m, which == 0 ? Stream::kMetrics : Stream::kResults)) {
          next_socket_ = (which + 1) % 2;
          return &t_;
        }
      }
    }
    const auto now = std::chrono::steady_clock::now();
    if (timeout_ms >= 0 && now >= deadline) return nullptr;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now).count();
    poll_items(items, 2, timeout_ms < 0 ? 100 : std::max<int64_t>(1, std::min<int64_t>(100, left)));
  }
}

}  // namespace mcil::net
