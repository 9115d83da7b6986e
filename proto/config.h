// loading, overriding and validating mcil configs (proto/config.proto).
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "proto/config.pb.h"

namespace mcil {

// a config problem; the message names the file/field and what was wrong.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// names of the configs compiled into the binary ("cpu", "paper", ...).
std::vector<std::string> embedded_config_names();

// parses text-format config; `origin` names the source in error messages.
proto::Config parse_config_text(std::string_view text, std::string_view origin);

// `name_or_path`: an embedded config name, or a path to a .pbtxt file. Overrides are
// "path.to.field=value" (repeated scalars take comma-separated values). Validates the result.
proto::Config load_config(std::string_view name_or_path, const std::vector<std::string>& overrides = {});

// applies one "a.b.c=value" override; unknown fields and unparsable values throw ConfigError.
void apply_override(proto::Config& cfg, std::string_view assignment);

// range and consistency checks; throws ConfigError naming the field.
void validate_config(const proto::Config& cfg);

// stable hash of the parts of the config that change tensor shapes or message meaning
// (model, lang, window sizes). Messages between processes carry it; mismatches are refused.
uint64_t config_hash(const proto::Config& cfg);

// the config as text format (for logs and run directories).
std::string config_to_text(const proto::Config& cfg);

}  // namespace mcil
