// socket options shared by every mcil ZeroMQ socket (internal to net/).
#pragma once
#include <cerrno>
#include <chrono>
#include <span>
#include <string>
#include <zmq.hpp>

#include "net/wire.h"
#include "proto/config.pb.h"

namespace mcil::net {

// no linger on close (a dying process must not hang on unsent batches), fast reconnects, ZMTP
// heartbeats so a dead TCP peer is noticed, and a size cap so garbage cannot exhaust memory.
inline void set_common_options(zmq::socket_t& s, const proto::NetConfig& n) {
  s.set(zmq::sockopt::linger, 0);
  s.set(zmq::sockopt::reconnect_ivl, 100);
  s.set(zmq::sockopt::reconnect_ivl_max, 1000);
  s.set(zmq::sockopt::heartbeat_ivl, n.heartbeat_ms());
  s.set(zmq::sockopt::heartbeat_timeout, n.peer_timeout_ms());
  s.set(zmq::sockopt::maxmsgsize, static_cast<int64_t>(n.max_message_mb()) << 20);
}

// zmq::poll that treats a signal (EINTR, e.g. Ctrl-C) as "nothing ready", so callers can
// check their stop flag instead of dying with "Interrupted system call".
inline int poll_items(zmq::pollitem_t* items, size_t n, int timeout_ms) {
  try {
    return zmq::poll(items, n, std::chrono::milliseconds(timeout_ms));
  } catch (const zmq::error_t& e) {
    if (e.num() == EINTR) return 0;
    throw;
  }
}

inline std::span<const uint8_t> bytes_of(const zmq::message_t& m) {
  return {static_cast<const uint8_t*>(m.data()), m.size()};
}

// one envelope into a fresh ZeroMQ message; advances h.seq.
inline zmq::message_t make_message(EnvelopeHeader& h, proto::MessageKind kind,
                                   const google::protobuf::MessageLite& payload) {
  ++h.seq;
  const EnvelopeSizes s = envelope_sizes(h, kind, payload);
  zmq::message_t m(s.total);
  write_envelope(h, kind, payload, s, static_cast<uint8_t*>(m.data()));
  return m;
}

// binds, naming the endpoint and the usual cause when it fails.
inline void bind_or_throw(zmq::socket_t& s, const std::string& endpoint, const char* what) {
  try {
    s.bind(endpoint);
  } catch (const zmq::error_t& e) {
    throw NetError(std::string(what) + ": cannot bind " + endpoint + ": " + e.what() +
                   (e.num() == EADDRINUSE ? " (another process holds it: a second learner rank/dashboard, or a "
                                            "stale one; change net.* endpoints with --set)"
                                          : ""));
  }
}

inline void connect_or_throw(zmq::socket_t& s, const std::string& endpoint, const char* what) {
  try {
    s.connect(endpoint);
  } catch (const zmq::error_t& e) {
    throw NetError(std::string(what) + ": cannot connect to " + endpoint + ": " + e.what());
  }
}

}  // namespace mcil::net
