#include "net/params.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/wire_format_lite.h>

#include <chrono>
#include <cstring>
#include <iterator>

#include "common/log.h"
#include "net/socket_util.h"
#include "proto/config.h"

namespace mcil::net {

namespace pb = google::protobuf;
using pb::internal::WireFormatLite;
using pb::io::CodedOutputStream;

ParamsPublisher::ParamsPublisher(const proto::Config& cfg, std::string sender, std::string endpoint)
    : endpoint_(endpoint.empty() ? cfg.net().params_endpoint() : std::move(endpoint)),
      gate_(ctx_, cfg.net(), {Channel::kParams}),
      xpub_(ctx_, zmq::socket_type::xpub) {
  header_.config_hash = config_hash(cfg);
  header_.sender = std::move(sender);
  set_common_options(xpub_, cfg.net());
  // every subscribe reaches us, also a second subscriber of the same (empty) topic.
  xpub_.set(zmq::sockopt::xpub_verbose, 1);
  // a slow evaluator drops publications instead of growing our memory (they are latest-wins).
  xpub_.set(zmq::sockopt::sndhwm, 2);
  gate_.apply(xpub_, Channel::kParams);  // admits evaluator keys only
  bind_or_throw(xpub_, endpoint_, "params publisher");
  kick_rx_ = zmq::socket_t(ctx_, zmq::socket_type::pair);
  kick_tx_ = zmq::socket_t(ctx_, zmq::socket_type::pair);
  const std::string kick = "inproc://mcil-params-kick";  // one publisher per context: the name is free
  kick_rx_.set(zmq::sockopt::linger, 0);
  kick_tx_.set(zmq::sockopt::linger, 0);
  kick_rx_.bind(kick);
  kick_tx_.connect(kick);
  thread_ = std::thread([this] { run(); });
}

ParamsPublisher::~ParamsPublisher() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  // what the thread sent last (the final parameters) goes out before the socket closes
  xpub_.set(zmq::sockopt::linger, kFinalLingerMs);
}

void ParamsPublisher::publish(int64_t step, uint64_t layout_hash, std::span<const float> params) {
  // Params {step=1, layout_hash=2, count=3, data=4} written by hand so the floats are copied once,
  // straight into the message (proto/messages.proto; the test parses it back with protobuf).
  const size_t data_bytes = params.size_bytes();
  const int64_t count = static_cast<int64_t>(params.size());
  const size_t payload = 1 + CodedOutputStream::VarintSize64(static_cast<uint64_t>(step)) + 1 + 8 + 1 +
                         CodedOutputStream::VarintSize64(static_cast<uint64_t>(count)) + 1 +
                         CodedOutputStream::VarintSize64(data_bytes) + data_bytes;
  // built outside the lock: the sending thread only waits for the hand-over, not the copy.
  EnvelopeHeader h{header_.config_hash, header_.sender, seq_.fetch_add(1) + 1};
  zmq::message_t m(envelope_size_raw(h, proto::PARAMS, payload));
  uint8_t* p = write_envelope_header(h, proto::PARAMS, payload, static_cast<uint8_t*>(m.data()));
  p = WireFormatLite::WriteInt64ToArray(1, step, p);
  p = WireFormatLite::WriteFixed64ToArray(2, layout_hash, p);
  p = WireFormatLite::WriteInt64ToArray(3, count, p);
  p = WireFormatLite::WriteTagToArray(4, WireFormatLite::WIRETYPE_LENGTH_DELIMITED, p);
  p = CodedOutputStream::WriteVarint64ToArray(data_bytes, p);
  if (data_bytes) std::memcpy(p, params.data(), data_bytes);
  std::unique_lock lock(mu_);
  pending_ = std::move(m);
  (void)kick_tx_.send(zmq::message_t(), zmq::send_flags::dontwait);
}

void ParamsPublisher::run() {
  using Clock = std::chrono::steady_clock;
  // sndhwm drops a publication for a subscriber whose pipe is still full, and that can be the
  // newest, which nothing would send again: the latest goes out once more at each of these
  // delays after it was first sent, unless a newer one has gone out (subscribers skip what they
  // already have, by sender and seq, before parsing).
  constexpr std::chrono::milliseconds kResendAfter[] = {std::chrono::milliseconds(1000),
                                                        std::chrono::milliseconds(4000)};
  std::optional<zmq::message_t> latest;
  Clock::time_point latest_sent_at;
  size_t resends_done = std::size(kResendAfter);
  zmq::pollitem_t items[2] = {{xpub_.handle(), 0, ZMQ_POLLIN, 0}, {kick_rx_.handle(), 0, ZMQ_POLLIN, 0}};
  while (true) {
    const bool stopping = stop_;  // this round still sends what publish() handed over last
    poll_items(items, 2, 50);     // the timeout bounds shutdown and the re-sends' lateness
    bool resend = false, fresh = false;
    zmq::message_t sub;
    while (kick_rx_.recv(sub, zmq::recv_flags::dontwait)) {
    }
    while (xpub_.recv(sub, zmq::recv_flags::dontwait)) {
      if (sub.size() >= 1 && static_cast<const uint8_t*>(sub.data())[0] == 1) {
        ++joins_;
        resend = true;
      }
    }
    {
      std::unique_lock lock(mu_);
      if (pending_) {
        latest = std::move(pending_);
        pending_.reset();
        fresh = true;
      }
    }
    const Clock::time_point now = Clock::now();
    if (fresh) {
      latest_sent_at = now;
      resends_done = 0;
    } else if (resends_done < std::size(kResendAfter) && now - latest_sent_at >= kResendAfter[resends_done]) {
      ++resends_done;
      resend = true;
    }
    if ((fresh || resend) && latest) {
      zmq::message_t copy;
      copy.copy(*latest);  // shares the buffer (reference counted), no 100 MB copy
      if (xpub_.send(copy, zmq::send_flags::dontwait)) ++sent_;
    }
    // stopping, the last publication (the final parameters: nothing newer will come) still
    // waits for its first re-send if anyone subscribed; then the thread ends
    if (stopping && !(joins_ > 0 && latest && resends_done == 0)) break;
  }
}

ParamsSubscriber::ParamsSubscriber(const proto::Config& cfg, uint64_t layout_hash, std::string endpoint)
    : hash_(config_hash(cfg)), layout_(layout_hash), sub_(ctx_, zmq::socket_type::sub), drops_("params subscriber") {
  set_common_options(sub_, cfg.net());
  sub_.set(zmq::sockopt::conflate, 1);  // keep only the newest publication
  sub_.set(zmq::sockopt::subscribe, "");
  curve_client(sub_, cfg.net(), Channel::kParams);  // an evaluator key
  connect_or_throw(sub_, endpoint.empty() ? cfg.net().params_endpoint() : endpoint, "params subscriber");
}

ParamsSubscriber::~ParamsSubscriber() = default;

const ParamsView* ParamsSubscriber::next(int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(std::max(0, timeout_ms));
  zmq::pollitem_t item{sub_.handle(), 0, ZMQ_POLLIN, 0};
  while (true) {
    zmq::message_t m;
    while (sub_.recv(m, zmq::recv_flags::dontwait)) {
      EnvelopeView env;
      std::string what;
      Drop d = read_envelope(bytes_of(m), hash_, proto::PARAMS, &env, &what);
      // a re-send (for a late joiner, or the publisher's delayed ones) repeats the last
      // publication: skip what we already returned, before parsing its floats again.
      if (d == Drop::kNone && have_last_ && env.seq == last_seq_ && env.sender == last_sender_) continue;
      if (d == Drop::kNone && !scratch_.ParseFromArray(env.payload.data(), static_cast<int>(env.payload.size()))) {
        d = Drop::kPayload;
        what = "PARAMS from '" + cut_text(env.sender, kMaxNameBytes) + "' does not parse";
      }
      if (d == Drop::kNone &&
          (scratch_.count() < 0 || scratch_.data().size() != static_cast<size_t>(scratch_.count()) * 4)) {
        d = Drop::kShape;
        what = "PARAMS count " + std::to_string(scratch_.count()) + " but " + std::to_string(scratch_.data().size()) +
               " data bytes";
      }
      if (d == Drop::kNone && layout_ != 0 && scratch_.layout_hash() != layout_) {
        d = Drop::kShape;
        what = "PARAMS of another parameter layout (a different model build or config)";
      }
      if (d != Drop::kNone) {
        drops_.add(d, what);
        continue;
      }
      have_last_ = true;
      last_seq_ = env.seq;
      last_sender_ = env.sender;
      view_.step = scratch_.step();
      view_.layout_hash = scratch_.layout_hash();
      view_.data = {reinterpret_cast<const float*>(scratch_.data().data()), static_cast<size_t>(scratch_.count())};
      view_.sender = last_sender_;
      view_.seq = env.seq;
      return &view_;
    }
    const auto now = std::chrono::steady_clock::now();
    if (timeout_ms >= 0 && now >= deadline) return nullptr;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now).count();
    poll_items(&item, 1, timeout_ms < 0 ? 100 : std::max<int64_t>(1, std::min<int64_t>(100, left)));
  }
}

}  // namespace mcil::net
