#include "evaluator/parallel.h"

#include <poll.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <set>
#include <stdexcept>

#include "common/log.h"

namespace mcil::eval {

namespace {

struct Child {
  int evaluator = 0;
  pid_t pid = -1;
  int fd = -1;
  std::vector<int> items;  // assigned, in order
  std::set<int> finished;
  int in_flight = -1;
  std::string buf;
  bool replacement = false;
};

void write_all(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    ssize_t w = ::write(fd, s.data() + off, s.size() - off);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) _exit(3);  // the parent is gone: nothing to report to
    off += static_cast<size_t>(w);
  }
}

[[noreturn]] void child_main(int evaluator, int fd, const std::vector<int>& items, const MakeWorker& make) {
  int code = 0;
  try {
    auto run = make(evaluator);
    for (int i : items) {
      write_all(fd, "S " + std::to_string(i) + "\n");
      std::string line = run(i);
      for (char& c : line)
        if (c == '\n') c = ' ';
      write_all(fd, "R " + std::to_string(i) + " " + line + "\n");
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "evaluator %d: %s\n", evaluator, e.what());
    code = 2;
  }
  ::close(fd);
  std::fflush(nullptr);
  _exit(code);  // no atexit handlers or destructors of the parent's objects in the child
}

Child spawn(int evaluator, std::vector<int> items, const MakeWorker& make) {
  int p[2];
  if (::pipe(p) != 0) throw std::runtime_error(std::string("eval: pipe: ") + std::strerror(errno));
  std::fflush(nullptr);
  const pid_t parent = ::getpid();
  pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(std::string("eval: fork: ") + std::strerror(errno));
  if (pid == 0) {
    // a worker dies with its evaluator, even one killed by SIGKILL (`mcil run` killed leaves no
    // episode running); the pid check closes the race with an evaluator dead before prctl.
    if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || ::getppid() != parent) _exit(4);
    ::close(p[0]);
    child_main(evaluator, p[1], items, make);
  }
  ::close(p[1]);
  Child c;
  c.evaluator = evaluator;
  c.pid = pid;
  c.fd = p[0];
  c.items = std::move(items);
  return c;
}

}  // namespace

ParallelReport run_parallel(int n, int evaluators, const MakeWorker& make_worker,
                            const std::function<void(int, int, const std::string&)>& sink,
                            const std::function<bool()>& cancelled) {
  if (evaluators < 1) throw std::invalid_argument("eval: --evaluators must be >= 1");
  ParallelReport rep;
  std::vector<Child> kids;
  for (int e = 0; e < evaluators; ++e) {
    std::vector<int> items;
    for (int i = e; i < n; i += evaluators) items.push_back(i);
    if (!items.empty()) kids.push_back(spawn(e, std::move(items), make_worker));
  }
  while (!kids.empty()) {
    if (cancelled && cancelled()) {
      for (Child& c : kids) {
        ::kill(c.pid, SIGKILL);
        ::close(c.fd);
        while (::waitpid(c.pid, nullptr, 0) < 0 && errno == EINTR) {
        }
        if (c.in_flight >= 0) rep.lost.push_back(c.in_flight);
        for (int i : c.items)
          if (!c.finished.count(i) && i != c.in_flight) rep.not_run.push_back(i);
      }
      rep.cancelled = true;
      return rep;
    }
    std::vector<pollfd> fds(kids.size());
    for (size_t k = 0; k < kids.size(); ++k) fds[k] = {kids[k].fd, POLLIN, 0};
    if (::poll(fds.data(), fds.size(), 1000) < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(std::string("eval: poll: ") + std::strerror(errno));
    }
    for (size_t k = 0; k < kids.size(); ++k) {
      if (!(fds[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      Child& c = kids[k];
      char tmp[65536];
      ssize_t r = ::read(c.fd, tmp, sizeof tmp);
      if (r < 0 && errno == EINTR) continue;
      if (r > 0) {
        c.buf.append(tmp, static_cast<size_t>(r));
        size_t nl;
        while ((nl = c.buf.find('\n')) != std::string::npos) {
          std::string line = c.buf.substr(0, nl);
          c.buf.erase(0, nl + 1);
          if (line.size() > 2 && line[0] == 'S') {
            c.in_flight = std::stoi(line.substr(2));
          } else if (line.size() > 2 && line[0] == 'R') {
            const size_t sp = line.find(' ', 2);
            const int item = std::stoi(line.substr(2, sp - 2));
            c.finished.insert(item);
            c.in_flight = -1;
            ++rep.done;
            sink(item, c.evaluator, sp == std::string::npos ? "" : line.substr(sp + 1));
          }
        }
        continue;
      }
      // end of stream: the evaluator exited; reap it and see how.
      ::close(c.fd);
      int status = 0;
      while (::waitpid(c.pid, &status, 0) < 0 && errno == EINTR) {
      }
      const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
      std::vector<int> rest;
      for (int i : c.items)
        if (!c.finished.count(i) && i != c.in_flight) rest.push_back(i);
      if (!ok) {
        ++rep.deaths;
        const std::string how = WIFSIGNALED(status) ? "killed by signal " + std::to_string(WTERMSIG(status))
                                                    : "exited with status " + std::to_string(WEXITSTATUS(status));
        MCIL_LOG(WARN) << "evaluator " << c.evaluator << " (pid " << c.pid << ") " << how << "; "
                       << (c.in_flight >= 0 ? "lost episode " + std::to_string(c.in_flight) : "no episode in flight")
                       << ", " << rest.size() << " to reassign";
        if (c.in_flight >= 0) rep.lost.push_back(c.in_flight);
      }
      const bool progressed = !c.finished.empty() || c.in_flight >= 0;
      Child next;
      bool respawn = false;
      if (!rest.empty()) {
        if (!ok && (progressed || !c.replacement)) {
          respawn = true;
        } else {  // a replacement that got nowhere, or a clean exit with items left: give up on them
          MCIL_LOG(ERROR) << "evaluator " << c.evaluator << ": " << rest.size() << " episodes not run";
          rep.lost.insert(rep.lost.end(), rest.begin(), rest.end());
        }
      }
      const int ev = c.evaluator;
      kids.erase(kids.begin() + static_cast<long>(k));
      if (respawn) {
        kids.push_back(spawn(ev, std::move(rest), make_worker));
        kids.back().replacement = true;
      }
      break;  // fds no longer matches kids: poll again
    }
  }
  return rep;
}

}  // namespace mcil::eval
