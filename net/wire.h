// the wire format between mcil processes: Envelope framing, Batch encode/decode with shape
// checks, and drop accounting (proto/messages.proto, net/README.md "Versioning").
#pragma once
#include <array>
#include <atomic>
#include <bit>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>

#include "proto/config.pb.h"
#include "proto/messages.pb.h"

namespace mcil::net {

static_assert(std::endian::native == std::endian::little, "bulk arrays are sent as host little-endian bytes");

// bumped whenever a message's meaning changes; receivers refuse other versions.
// 2: Hello, Heartbeat and Batch carry the sender's restart nonce (process_nonce), and a loader's
//    batches are drawn from a stream that depends on it; a version-1 loader would resend its
//    earlier batches after a restart, so it is refused by name rather than taken.
// 3: telemetry publishers (XPUB) answer a dashboard that has just attached with their history
//    (METRICS_HISTORY, RESULTS_HISTORY: net/history.h); a version-2 dashboard would count those
//    as unknown kinds, and a version-3 one would show a version-2 learner's run from the moment
//    it attached only, so the two refuse each other by name ("rebuild one side").
inline constexpr uint32_t kWireVersion = 3;
inline constexpr int kStateDim = 19;   // docs/design.md §2 state vector
inline constexpr int kProprioDim = 8;  // gripper position 3, euler 3, fingers 2
inline constexpr int kActionDim = 8;
inline constexpr int kTaskCount = 18;

// a local misuse (bad flag, bad view handed to a sender); messages from the wire never throw.
struct NetError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// why a received message was dropped.
enum class Drop : int {
  kNone = 0,
  kMalformed,   // not an Envelope, truncated, wrong frame count, too large
  kVersion,     // Envelope.version != kWireVersion
  kConfigHash,  // sender runs a different config (model/lang/window shapes)
  kKind,        // a kind this socket does not take
  kPayload,     // payload bytes do not parse as the message of `kind`
  kShape,       // sizes inconsistent with B, T, dims, or values out of range
  kDataset,     // a dataset this receiver was not told to take
  kTooLarge,    // larger than the limit of its kind (max_message_bytes), refused before parsing
  kCredit,      // a batch from a connection holding no credit for its dataset (not stashed)
  kPeers,       // a new sender name or connection past the table's cap (PeerTable::kMaxPeers)
  kCount
};
const char* drop_name(Drop d);

// ---- limits on what is taken from the wire (net/README.md "Limits": all of them, in one table)

// HELLO, HEARTBEAT, CREDIT, METRICS, EVAL_RESULT, METRICS_HISTORY and RESULTS_HISTORY envelopes
// larger than this are refused before their payload is parsed; the largest legitimate one (a
// learner's Metrics with kMaxPeers loaders) is ~15 KB.
inline constexpr size_t kMaxControlBytes = size_t{64} << 10;
// entries of one repeated field of a control message (Hello.datasets, Credit.grants,
// Metrics.values, Metrics.peers, ResultHistory.tallies); a message with more is refused after
// parsing, before use.
inline constexpr int kMaxRepeated = 256;
// points of one MetricHistory (net/history.h); one with more is refused (bad_shape) before use.
// 512 points of 24 bytes (step, time, value) are 12 KB, well within kMaxControlBytes.
inline constexpr int kMaxHistoryPoints = 512;
static_assert(static_cast<size_t>(kMaxHistoryPoints) * 24 + 1024 < kMaxControlBytes,
              "a full MetricHistory must fit a control message");
// names taken from the wire (sender, role, host, dataset) are cut to this many bytes, "..." included.
inline constexpr size_t kMaxNameBytes = 128;
// what a drop's log line quotes of the message is cut to this many bytes, "..." included.
inline constexpr size_t kMaxLogBytes = 400;

// `s` itself if it has at most `max` bytes (max >= 4), else its first max - 3 bytes and "...".
std::string cut_text(std::string_view s, size_t max);

// the largest envelope a legitimate BATCH is under `cfg`: train.batch_sequences sequences of
// train.window_max frames, each with the largest observation (pixels of sim.image_size plus
// proprio) and the largest goal of any kind (an image, 256 tokens or a model.pretrained_dim
// embedding), plus 64 KiB for the fixed fields and the envelope; at most net.max_message_mb.
size_t max_batch_bytes(const proto::Config& cfg);
// the largest legitimate envelope of `kind` (raw MessageKind): max_batch_bytes for BATCH,
// net.max_message_mb for PARAMS, kMaxControlBytes for everything else.
size_t max_message_bytes(const proto::Config& cfg, uint32_t kind);
// ZMQ_MAXMSGSIZE for a socket whose largest legitimate message is `limit` bytes: the limit plus
// up to 1 MiB (at most the limit again) of room, so a message a little over it (or one grown by
// CURVE's few bytes of framing) reaches the receiver's counter as kTooLarge; ZeroMQ refuses
// anything larger before allocating it (and drops that connection).
inline int64_t zmq_max_message(size_t limit) {
  return static_cast<int64_t>(limit + (limit < (size_t{1} << 20) ? limit : (size_t{1} << 20)));
}
// Drop::kTooLarge (with `what` filled) if a frame of `frame_bytes` holding `kind` from `sender`
// is larger than `limit`, else Drop::kNone.
Drop check_size(size_t frame_bytes, size_t limit, uint32_t kind, std::string_view sender, std::string* what);

// counts drops by reason and logs them at most once a second per reason (with how many were
// suppressed), so a flood of garbage cannot flood the log. thread-compatible, not thread-safe.
class DropCounter {
 public:
  explicit DropCounter(std::string where) : where_(std::move(where)) {}
  void add(Drop d, std::string_view what);
  uint64_t count(Drop d) const { return counts_[static_cast<int>(d)]; }
  uint64_t total() const;

 private:
  std::string where_;
  std::array<uint64_t, static_cast<int>(Drop::kCount)> counts_{};
  std::array<uint64_t, static_cast<int>(Drop::kCount)> suppressed_{};
  std::array<std::chrono::steady_clock::time_point, static_cast<int>(Drop::kCount)> last_log_{};
};

// the envelope of a received message; sender and payload point into the received bytes.
struct EnvelopeView {
  uint32_t version = 0;
  uint64_t config_hash = 0;
  std::string_view sender;
  uint64_t seq = 0;
  uint32_t kind = 0;  // proto::MessageKind, raw (unknown kinds are reported, not mapped)
  std::span<const uint8_t> payload;
};

// the sender's side of every envelope.
struct EnvelopeHeader {
  uint64_t config_hash = 0;
  std::string sender;
  uint64_t seq = 0;  // the next seq; write_envelope does not advance it
};

// sizes of an envelope around `payload` (computes and caches the payload's size).
struct EnvelopeSizes {
  size_t payload = 0, total = 0;
};
EnvelopeSizes envelope_sizes(const EnvelopeHeader& h, proto::MessageKind kind,
                             const google::protobuf::MessageLite& payload);
// writes the envelope into dst[0, sizes.total): one serialization, the payload in place (no
// temporary string). `sizes` must come from envelope_sizes on the unchanged payload.
void write_envelope(const EnvelopeHeader& h, proto::MessageKind kind, const google::protobuf::MessageLite& payload,
                    const EnvelopeSizes& sizes, uint8_t* dst);
// the same for a payload the caller writes itself (bulk bytes copied straight into the message):
// size of the whole envelope for a payload of `payload_size` bytes, and writes the envelope
// header into dst, returning where the payload's bytes go.
size_t envelope_size_raw(const EnvelopeHeader& h, proto::MessageKind kind, size_t payload_size);
uint8_t* write_envelope_header(const EnvelopeHeader& h, proto::MessageKind kind, size_t payload_size, uint8_t* dst);
// convenience for tests and small messages.
std::string encode_envelope(const EnvelopeHeader& h, proto::MessageKind kind,
                            const google::protobuf::MessageLite& payload);

// parses the envelope without copying and checks version and config hash. `expect_kind`
// KIND_UNKNOWN accepts any known kind. Returns Drop::kNone or why (with `what` filled).
Drop read_envelope(std::span<const uint8_t> bytes, uint64_t expect_hash, proto::MessageKind expect_kind,
                   EnvelopeView* out, std::string* what);

// one batch of one context dataset, as spans into someone else's memory: the loader's arrays
// when sending, the received message when decoded. Spans not used by obs/goal stay empty.
struct BatchView {
  std::string_view dataset;
  proto::GoalKind goal = proto::GOAL_UNKNOWN;
  proto::ObsKind obs = proto::OBS_UNKNOWN;
  int32_t B = 0, T = 0;
  int32_t H = 0, W = 0;                    // pixels and goal images
  int32_t L = 0;                           // token slots
  int32_t E = 0;                           // embedding width
  std::span<const int32_t> lengths;        // [B], 1..T
  std::span<const float> states;           // [B,T,19]            OBS_STATE
  std::span<const uint8_t> pixels;         // [B,T,H,W,3]         OBS_PIXELS
  std::span<const float> proprio;          // [B,T,8]             OBS_PIXELS
  std::span<const uint8_t> actions;        // [B,T,8] bins
  std::span<const float> goal_state;       // [B,19]              GOAL_STATE
  std::span<const uint8_t> goal_image;     // [B,H,W,3]           GOAL_IMAGE
  std::span<const float> goal_proprio;     // [B,8] or empty      GOAL_IMAGE
  std::span<const int32_t> tokens;         // [B,L]               GOAL_LANG_TOKENS
  std::span<const int32_t> token_lengths;  // [B], 0..L           GOAL_LANG_TOKENS
  std::span<const float> embeddings;       // [B,E]               GOAL_LANG_EMBEDDING
  std::span<const int32_t> task_ids;       // [B], 0..17          GOAL_TASK_ID
  uint32_t loader_id = 0;
  uint64_t loader_seed = 0;
  uint64_t batch_index = 0;
  uint64_t loader_nonce = 0;  // the sending process's process_nonce (set by BatchSender::send)
  std::string_view sender;    // decoded only: Envelope.sender
};

// what a batch may look like under a config; shape checks use it on both ends.
struct BatchLimits {
  int32_t max_b = 4096;
  int32_t max_t = 32;         // train.window_max
  int32_t image_size = 64;    // sim.image_size; pixels and goal images are square
  int32_t embed_dim = 512;    // model.pretrained_dim
  int32_t vocab_size = 512;   // lang.vocab_size
  int32_t max_tokens = 256;   // L
  int32_t action_bins = 256;  // model.action_bins (<= 256: actions are uint8)
};
BatchLimits batch_limits(const proto::Config& cfg);

// goal kind of a train.datasets[].goal name ("state", "image", "lang_scratch", ...).
proto::GoalKind goal_kind_from_name(std::string_view name);
const char* goal_kind_name(proto::GoalKind g);

// checks every size and value range of `v`; returns "" or what is wrong ("states has 100 floats,
// expected B*T*19 = 1216"). Used by senders (throwing) and receivers (dropping).
std::string check_batch(const BatchView& v, const BatchLimits& lim);

// copies the view's arrays into `out` (reusing its buffers). The view must pass check_batch.
void batch_to_proto(const BatchView& v, proto::Batch* out);
// points `out` into `b`'s strings and checks shapes; returns Drop::kNone or kShape with `what`.
Drop batch_from_proto(const proto::Batch& b, const BatchLimits& lim, BatchView* out, std::string* what);

// decodes one received message into a Batch. `scratch` is reused between calls (no allocation
// once warm); `out` points into it and stays valid until scratch is next changed.
Drop decode_batch(std::span<const uint8_t> bytes, uint64_t expect_hash, const BatchLimits& lim, proto::Batch* scratch,
                  BatchView* out, std::string* what);

// "host" name of this machine for Hello messages.
std::string host_name();
int64_t unix_ms();

// this process's restart nonce: random per process start (std::random_device mixed with the pid
// and the time), never 0, the same on every call in one process (a child forked without exec
// gets its own). Sent in Hello/Heartbeat/Batch, so a receiver tells a restarted process (same
// name, new nonce) and two processes with one name (two nonces alive together) apart.
uint64_t process_nonce();

}  // namespace mcil::net
