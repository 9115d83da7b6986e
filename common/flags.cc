#include "common/flags.h"

#include <cmath>
#include <cstdio>
#include <sstream>

namespace mcil {

Flags::Flags(std::string command, std::string summary) : command_(std::move(command)), summary_(std::move(summary)) {}

void Flags::add(const std::string& name, const std::string& def, const std::string& help) {
  specs_[name] = Spec{def, help, false};
  order_.push_back(name);
}

void Flags::add_bool(const std::string& name, const std::string& help) {
  specs_[name] = Spec{"false", help, true};
  order_.push_back(name);
}

void Flags::add_config_flags(const std::string& def) {
  add("config", def, "embedded config name (cpu, paper, ...) or path to a .pbtxt file");
  config_flags_ = true;
}

bool Flags::parse(int argc, char** argv) {
  for (int i = 0; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::fputs(help().c_str(), stdout);
      return false;
    }
    if (a == "--") {
      for (++i; i < argc; ++i) pos_.push_back(argv[i]);
      break;
    }
    if (a.rfind("--", 0) != 0 || a.size() == 2) {
      pos_.push_back(a);
      continue;
    }
    std::string name = a.substr(2), value;
    bool has_value = false;
    if (auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    if (name == "set" && config_flags_) {
      if (!has_value) {
        if (i + 1 >= argc) throw FlagError(command_ + ": --set needs path.to.field=value");
        value = argv[++i];
      }
      sets_.push_back(value);
      continue;
    }
    auto it = specs_.find(name);
    if (it == specs_.end()) throw FlagError(command_ + ": unknown flag --" + name + " (see " + command_ + " --help)");
    if (it->second.is_bool) {
      if (has_value && value != "true" && value != "false")
        throw FlagError(command_ + ": --" + name + " takes no value (or =true/=false)");
      values_[name] = has_value ? value : "true";
      continue;
    }
    if (!has_value) {
      if (i + 1 >= argc) throw FlagError(command_ + ": --" + name + " needs a value");
      value = argv[++i];
    }
    values_[name] = value;
  }
  return true;
}

std::string Flags::str(const std::string& name) const {
  if (auto v = values_.find(name); v != values_.end()) return v->second;
  auto s = specs_.find(name);
  if (s == specs_.end()) throw FlagError(command_ + ": flag --" + name + " was never declared");
  return s->second.def;
}

int64_t Flags::i64(const std::string& name) const {
  const std::string v = str(name);
  try {
    size_t used = 0;
    int64_t x = std::stoll(v, &used);
    if (used != v.size()) throw std::invalid_argument(v);
    return x;
  } catch (const std::exception&) {
    throw FlagError(command_ + ": --" + name + " wants an integer, got '" + v + "'");
  }
}

double Flags::f64(const std::string& name) const {
  const std::string v = str(name);
  try {
    size_t used = 0;
    double x = std::stod(v, &used);
    // stod reads "nan" and "inf" too, which no flag means
    if (used != v.size() || !std::isfinite(x)) throw std::invalid_argument(v);
    return x;
  } catch (const std::exception&) {
    throw FlagError(command_ + ": --" + name + " wants a finite number, got '" + v + "'");
  }
}

bool Flags::on(const std::string& name) const { return str(name) == "true"; }

bool Flags::given(const std::string& name) const { return values_.count(name) > 0; }

std::string Flags::help() const {
  std::ostringstream os;
  os << "usage: mcil " << command_ << " [flags]"
     << "\n\n"
     << summary_ << "\n\nflags:\n";
  for (const auto& n : order_) {
    const Spec& s = specs_.at(n);
    os << "  --" << n << (s.is_bool ? "" : " VALUE") << "\n      " << s.help;
    if (!s.is_bool && !s.def.empty()) os << " (default: " << s.def << ")";
    os << "\n";
  }
  if (config_flags_)
    os << "  --set path.to.field=value\n      override a config field (repeatable), e.g. --set model.rnn_hidden=512\n";
  return os.str();
}

}  // namespace mcil
