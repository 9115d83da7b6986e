// metrics, eval results and heartbeats to the dashboard (net/README.md "Telemetry").
//
// The dashboard binds a SUB on net.metrics_endpoint and another on net.results_endpoint; the
// learner (metrics) and evaluators (results) connect an XPUB to them. With CURVE the metrics socket
// admits the learner's key only and the results socket evaluator keys only (net/curve.h), and
// each socket takes only its own kind (besides hello/heartbeat). Either side may start first.
// A publisher is an XPUB in manual mode (ZMQ_XPUB_MANUAL): the subscription a dashboard's SUB
// sends on connecting tells it that a dashboard has just attached; it applies that subscription
// itself (until then the new connection gets nothing) and answers with its history before
// anything else (the learner one METRICS_HISTORY per metric, an evaluator one RESULTS_HISTORY
// per parameter version; net/history.h), so a dashboard that joins late shows the run from step
// 0 and then everything live. Every publisher's heartbeat thread says "alive" every net.heartbeat_ms, so
// health shows up within a heartbeat.
#pragma once
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "net/curve.h"
#include "net/health.h"
#include "net/history.h"
#include "net/wire.h"

namespace mcil::net {

enum class Stream { kMetrics, kResults };

class TelemetryPublisher {
 public:
  // sender name is "<role>-<id>". `endpoint` empty: the stream's net.* endpoint. With CURVE it
  // connects with the stream's client key: the learner's for metrics, an evaluator's for results.
  TelemetryPublisher(const proto::Config& cfg, Stream stream, std::string role, uint32_t id, std::string endpoint = "");
  ~TelemetryPublisher();
  TelemetryPublisher(const TelemetryPublisher&) = delete;
  TelemetryPublisher& operator=(const TelemetryPublisher&) = delete;

  // never block: with no dashboard connected the message is not sent, but it is kept in the
  // history (metrics on the metrics stream, results on the results stream) for a later one.
  void send(const proto::Metrics& m);
  void send(const proto::EvalResult& r);
  // a point from before this process (a resumed learner's metrics file) into `name`'s history;
  // points must come in increasing step order, before the live ones.
  void seed(std::string_view name, const HistoryPoint& p);
  void set_status(std::string status);  // shown with the next heartbeat
  const std::string& name() const { return name_; }
  uint64_t attaches() const { return attaches_.load(); }  // dashboards that attached (and got the history)

  static constexpr size_t kMaxHistoryMetrics = 64;  // metric names kept in the history (more: not kept)

 private:
  void beat_loop();
  // under mu_: reads the (un)subscriptions that arrived and applies each to the connection that
  // sent it; after each subscription (a dashboard attached) sends the Hello and the history.
  void serve_attaches();
  void send_history();
  void record(std::string_view name, const HistoryPoint& p);                        // under mu_
  void put(proto::MessageKind kind, const google::protobuf::MessageLite& payload);  // under mu_
  proto::Hello hello_message() const;
  proto::Heartbeat heartbeat_message() const;  // under mu_ (reads status_)

  proto::Config cfg_;
  Stream stream_;
  std::string role_, name_, endpoint_;
  uint32_t id_;
  int64_t started_ms_ = unix_ms();  // for the Hello (sent again to each dashboard that attaches)
  zmq::context_t ctx_{1};
  zmq::socket_t pub_;
  EnvelopeHeader header_;
  std::thread beat_;
  std::mutex mu_;
  std::string status_;
  std::map<std::string, History, std::less<>> histories_;  // metrics stream
  ResultTallies tallies_;                                  // results stream
  std::atomic<uint64_t> sent_{0}, attaches_{0};
  std::atomic<bool> stop_{false};
};

// one received telemetry message; only the field of `kind` is filled.
struct Telemetry {
  proto::MessageKind kind = proto::KIND_UNKNOWN;
  std::string sender;
  proto::Metrics metrics;
  proto::EvalResult result;
  proto::Heartbeat heartbeat;
  proto::Hello hello;
  proto::MetricHistory metric_history;  // METRICS_HISTORY, checked (check_metric_history)
  proto::ResultHistory result_history;  // RESULTS_HISTORY, checked (check_result_history)
};

class TelemetryCollector {
 public:
  // binds the metrics and results endpoints (override them with the two strings).
  explicit TelemetryCollector(const proto::Config& cfg, std::string metrics_endpoint = "",
                              std::string results_endpoint = "");
  ~TelemetryCollector();

  // the next message (metrics, result, either history, hello or heartbeat), waiting up to timeout_ms (< 0:
  // forever); nullptr on timeout. Valid until the next call.
  const Telemetry* next(int timeout_ms);
  std::vector<proto::PeerStatus> peers() { return health_.snapshot(); }
  int alive() const { return health_.alive_count(); }
  const DropCounter& drops() const { return drops_; }
  uint64_t auth_refused() const { return gate_.refused(); }            // CURVE handshakes with keys not admitted
  uint64_t auth_refused_keys() const { return gate_.refused_keys(); }  // distinct such keys

 private:
  // parses `m`, received on `stream`'s socket, into t_; false (counted in drops_) if refused.
  bool accept(const zmq::message_t& m, Stream stream);

  uint64_t hash_;
  zmq::context_t ctx_{1};
  ServerGate gate_;  // before the sockets: its ZAP handler must outlive them
  zmq::socket_t metrics_, results_;
  int next_socket_ = 0;  // which socket is read first next time (neither starves the other)
  Telemetry t_;
  DropCounter drops_;
  PeerTable health_;
};

}  // namespace mcil::net
