// what learner rank 0 tells the rest of the system (learner/README.md "Publishing"): the
// parameters every train.publish_every steps, versioned by step, to the evaluators
// (net::ParamsPublisher, XPUB on net.params_endpoint), and one Metrics message per log period to
// the dashboard (net::TelemetryPublisher, an XPUB connected to net.metrics_endpoint). Neither
// ever blocks training: a publication hands one copy of the parameters to a sending thread;
// metrics with no dashboard connected are not sent but kept in a bounded history
// (net/history.h), which a dashboard gets first when it attaches.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "net/params.h"
#include "net/telemetry.h"
#include "nn/params.h"
#include "proto/config.pb.h"
#include "proto/messages.pb.h"

namespace mcil::learner {

// crc32 of every tensor's name and shape and of the buffer size: a subscriber that built its
// model from another config (or another build) refuses the parameters instead of misreading them.
uint64_t param_layout_hash(const nn::Params& p);

// one log period of the learner, as it goes into a Metrics message.
struct LogPeriod {
  int64_t step = 0;
  double loss = 0;       // mean MCIL loss over the period
  double grad_norm = 0;  // of the last step, before clipping
  double frames_per_s = 0;
  double elapsed_s = 0;
  double data_wait_s = -1;  // seconds waited for batches in the period; < 0: not measured (left out)
  std::vector<std::string> datasets;
  std::vector<double> nll, kl;           // per dataset, means over the period
  std::vector<proto::PeerStatus> peers;  // loader health when batches come over the network
};

// the Metrics message of a period. value names: "loss", "nll/<dataset>", "kl/<dataset>",
// "grad_norm", "frames_per_s", "elapsed_s", "data_wait_s" (when measured), "params_published".
proto::Metrics make_metrics(const LogPeriod& l, uint64_t params_published);

// the rows of `mcil learn`'s metrics file (TSV; header "step loss nll_<d> kl_<d> ... grad_norm
// frames_per_s ...") at steps <= up_to_step, per metric under its published name (loss,
// nll/<d>, kl/<d>, grad_norm, frames_per_s), oldest first, times not known (0). A row at or
// below the step of the one before it (logged again after a resume) replaces the rows from its
// step on; short lines (cut by a crash) are skipped; a missing or foreign file gives nothing.
std::vector<std::pair<std::string, std::vector<net::HistoryPoint>>> read_metrics_history(const std::string& path,
                                                                                         int64_t up_to_step);

class Publisher {
 public:
  // binds the params XPUB (throws net::NetError naming the endpoint when it is taken) and
  // connects the metrics XPUB (net::TelemetryPublisher). Rank 0 only.
  Publisher(const proto::Config& cfg, const nn::Params& p);

  // publishes when step is a multiple of train.publish_every (<= 0: never), or always with force.
  void after_step(int64_t step, const nn::Params& p, bool force = false);
  void metrics(const LogPeriod& l);
  // a resumed learner: the metrics file's rows up to `up_to_step` go into the dashboard history
  // (net/history.h), so a dashboard attached later still shows the run from step 0.
  void seed_history(const std::string& metrics_path, int64_t up_to_step);
  int64_t last_published_step() const { return last_step_; }
  uint64_t published() const { return published_; }
  const std::string& params_endpoint() const { return params_.endpoint(); }

 private:
  int publish_every_;
  uint64_t layout_;
  net::ParamsPublisher params_;
  net::TelemetryPublisher telemetry_;
  int64_t last_step_ = -1;
  uint64_t published_ = 0;
};

// a Publisher on rank 0; nullptr on other ranks, when train.publish_every <= 0, or when the
// params endpoint cannot be bound (taken by another learner: a warning names it and training
// goes on without publishing, since evaluation must never stop training).
std::unique_ptr<Publisher> make_publisher(const proto::Config& cfg, const nn::Params& p, int rank);

}  // namespace mcil::learner
