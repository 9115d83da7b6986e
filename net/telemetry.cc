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
      stream_(stream),
      role_(std::move(role)),
      name_(role_ + "-" + std::to_string(id)),
      endpoint_(endpoint.empty() ? stream_endpoint(cfg, stream) : std::move(endpoint)),
      id_(id),
      pub_(ctx_, zmq::socket_type::xpub) {
  header_.config_hash = config_hash(cfg);
  header_.sender = name_;
  set_common_options(pub_, cfg.net());
  pub_.set(zmq::sockopt::sndhwm, 1000);  // room for a whole history (at most ~300 messages) and then some
  // manual subscriptions: every (un)subscription of a dashboard's SUB, a returning one's too, is
  // handed up and applied by serve_attaches, not by ZeroMQ: a new pipe gets nothing (no live
  // message) until its subscription is applied, and the Hello and history follow it at once
  pub_.set(zmq::sockopt::xpub_manual, 1);
  // a pipe only while connected: without it the pipe (and its subscription) outlives a dashboard
  // that went, so what was sent meanwhile would reach the next one before its history
  pub_.set(zmq::sockopt::immediate, 1);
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
  serve_attaches();  // a dashboard that has just attached gets the history before this message
  if (stream_ == Stream::kMetrics)
    for (const auto& v : m.values()) record(v.name(), HistoryPoint{m.step(), m.unix_ms(), v.value()});
  zmq::message_t msg = make_message(header_, proto::METRICS, m);
  if (pub_.send(msg, zmq::send_flags::dontwait)) ++sent_;
}

void TelemetryPublisher::send(const proto::EvalResult& r) {
  std::unique_lock lock(mu_);
  serve_attaches();
  if (stream_ == Stream::kResults) tallies_.add(r);
  zmq::message_t msg = make_message(header_, proto::EVAL_RESULT, r);
  if (pub_.send(msg, zmq::send_flags::dontwait)) ++sent_;
}

void TelemetryPublisher::seed(std::string_view name, const HistoryPoint& p) {
  std::unique_lock lock(mu_);
  if (stream_ == Stream::kMetrics) record(name, p);
}

void TelemetryPublisher::record(std::string_view name, const HistoryPoint& p) {
  if (name.empty()) return;
  auto it = histories_.find(name);
  if (it == histories_.end()) {
    if (histories_.size() >= kMaxHistoryMetrics) return;
    it = histories_.emplace(cut_text(name, kMaxNameBytes), History()).first;
  }
  it->second.add(p);
}

void TelemetryPublisher::put(proto::MessageKind kind, const google::protobuf::MessageLite& payload) {
  zmq::message_t msg = make_message(header_, kind, payload);
  (void)pub_.send(msg, zmq::send_flags::dontwait);
}

void TelemetryPublisher::serve_attaches() {
  // in manual mode (ZMQ_XPUB_MANUAL) the XPUB hands up each subscription (first byte 1) and
  // unsubscription (0, rest the topic) of its peers and applies none: ZMQ_SUBSCRIBE and
  // ZMQ_UNSUBSCRIBE set on it apply to the pipe whose message was received last. A dashboard's SUB
  // subscribes (to "") on every (re)connection; until that is applied here, its pipe matches no
  // message, so nothing live reaches it before the Hello and the history sent right after.
  // (An unsubscription ZeroMQ makes for a pipe that has gone names no pipe: setting it is a no-op.)
  try {
    zmq::message_t sub;
    while (pub_.recv(sub, zmq::recv_flags::dontwait)) {
      if (sub.size() < 1) continue;
      const auto* bytes = static_cast<const char*>(sub.data());
      const std::string topic(bytes + 1, sub.size() - 1);
      if (bytes[0] == 1) {
        pub_.set(zmq::sockopt::subscribe, topic);  // the pipe that sent it: the one just received
        ++attaches_;
        send_history();
      } else if (bytes[0] == 0) {
        pub_.set(zmq::sockopt::unsubscribe, topic);
      }
    }
  } catch (const zmq::error_t&) {
    // interrupted (EINTR): what was not read stays queued for the next call
  }
}

void TelemetryPublisher::send_history() {
  put(proto::HELLO, hello_message());  // who this is, for a dashboard that missed the first hello
  if (stream_ == Stream::kMetrics) {
    for (const auto& [name, h] : histories_) put(proto::METRICS_HISTORY, metric_history_message(name, h));
  } else {
    for (const proto::ResultHistory& r : tallies_.messages()) put(proto::RESULTS_HISTORY, r);
  }
}

void TelemetryPublisher::set_status(std::string status) {
  std::unique_lock lock(mu_);
  status_ = std::move(status);
}

proto::Hello TelemetryPublisher::hello_message() const {
  proto::Hello h;
  h.set_role(role_);
  h.set_id(id_);
  h.set_pid(getpid());
  h.set_host(host_name());
  h.set_started_unix_ms(started_ms_);
  h.set_nonce(process_nonce());
  return h;
}

proto::Heartbeat TelemetryPublisher::heartbeat_message() const {
  proto::Heartbeat hb;
  hb.set_role(role_);
  hb.set_id(id_);
  hb.set_unix_ms(unix_ms());
  hb.set_status(status_);
  hb.set_sent(sent_.load());
  hb.set_nonce(process_nonce());
  return hb;
}

void TelemetryPublisher::beat_loop() {
  // the heartbeat shares the socket under mu_ (sockets are not thread-safe); a tick is 20 ms, so
  // destruction is prompt and a dashboard that attaches gets the history within a tick.
  const auto period = std::chrono::milliseconds(cfg_.net().heartbeat_ms());
  auto next = std::chrono::steady_clock::now();
  bool hello = true;
  while (!stop_) {
    {
      std::unique_lock lock(mu_);
      serve_attaches();
      if (std::chrono::steady_clock::now() >= next) {
        next += period;
        if (hello)
          put(proto::HELLO, hello_message());
        else
          put(proto::HEARTBEAT, heartbeat_message());
        hello = false;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

TelemetryCollector::TelemetryCollector(const proto::Config& cfg, std::string metrics_endpoint,
                                       std::string results_endpoint)
    : hash_(config_hash(cfg)),
      gate_(ctx_, cfg.net(), {Channel::kMetrics, Channel::kResults}),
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
  gate_.apply(metrics_, Channel::kMetrics);
  gate_.apply(results_, Channel::kResults);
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

// the kinds each dashboard socket takes: its own stream's message and history, hello, heartbeat.
bool stream_takes(proto::MessageKind kind, Stream stream) {
  switch (kind) {
    case proto::HELLO:
    case proto::HEARTBEAT:
      return true;
    case proto::METRICS:
    case proto::METRICS_HISTORY:
      return stream == Stream::kMetrics;
    case proto::EVAL_RESULT:
    case proto::RESULTS_HISTORY:
      return stream == Stream::kResults;
    default:
      return false;
  }
}

bool parse_into(Telemetry& t, const void* p, int n) {
  switch (t.kind) {
    case proto::METRICS:
      return t.metrics.ParseFromArray(p, n);
    case proto::EVAL_RESULT:
      return t.result.ParseFromArray(p, n);
    case proto::METRICS_HISTORY:
      return t.metric_history.ParseFromArray(p, n);
    case proto::RESULTS_HISTORY:
      return t.result_history.ParseFromArray(p, n);
    case proto::HEARTBEAT:
      return t.heartbeat.ParseFromArray(p, n);
    case proto::HELLO:
      return t.hello.ParseFromArray(p, n);
    default:
      return false;
  }
}

// "" or what is wrong with the parsed message's shape: repeated fields past kMaxRepeated, a
// history that does not pass its check (net/history.h).
std::string shape_error(const Telemetry& t) {
  const int entries = t.kind == proto::METRICS ? std::max(t.metrics.values_size(), t.metrics.peers_size())
                      : t.kind == proto::HELLO ? t.hello.datasets_size()
                                               : 0;
  if (entries > kMaxRepeated)
    return "with " + std::to_string(entries) + " entries in a repeated field (at most " + std::to_string(kMaxRepeated) +
           ")";
  if (t.kind == proto::METRICS_HISTORY) return check_metric_history(t.metric_history);
  if (t.kind == proto::RESULTS_HISTORY) return check_result_history(t.result_history);
  return "";
}

// strings from the wire cut before anyone uses them.
void cut_names(Telemetry& t) {
  if (t.kind == proto::METRICS) {
    for (auto& v : *t.metrics.mutable_values()) cut(v.mutable_name(), kMaxNameBytes);
    for (auto& ps : *t.metrics.mutable_peers()) {
      cut(ps.mutable_sender(), kMaxNameBytes);
      cut(ps.mutable_role(), kMaxNameBytes);
    }
  } else if (t.kind == proto::METRICS_HISTORY) {
    cut(t.metric_history.mutable_name(), kMaxNameBytes);
  } else if (t.kind == proto::RESULTS_HISTORY) {
    for (auto& r : *t.result_history.mutable_tallies()) {
      cut(r.mutable_suite(), kMaxNameBytes);
      cut(r.mutable_task(), kMaxNameBytes);
    }
  } else if (t.kind == proto::HEARTBEAT) {
    cut(t.heartbeat.mutable_role(), kMaxNameBytes);
    cut(t.heartbeat.mutable_status(), kMaxLogBytes);
  } else if (t.kind == proto::HELLO) {
    cut(t.hello.mutable_role(), kMaxNameBytes);
    cut(t.hello.mutable_host(), kMaxNameBytes);
  }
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
  const std::string name = proto::MessageKind_Name(t_.kind) + " from " + t_.sender;
  // metrics and their history only from the learner's socket, results and theirs only from the evaluators'
  if (!stream_takes(t_.kind, stream)) {
    drops_.add(Drop::kKind, name + " on the " + where + " socket");
    return false;
  }
  if (!parse_into(t_, env.payload.data(), static_cast<int>(env.payload.size()))) {
    drops_.add(Drop::kPayload, name + " does not parse");
    return false;
  }
  // repeated fields and histories are bounded, strings from the wire cut, before anyone uses them
  if (const std::string bad = shape_error(t_); !bad.empty()) {
    drops_.add(Drop::kShape, name + " " + bad);
    return false;
  }
  cut_names(t_);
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
