#include "adaptive_mvs/learn/distributed.h"

#include <ATen/ATen.h>

#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <mutex>
#include <thread>

#ifdef AMVS_HAVE_C10D_GLOO
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#endif

namespace adaptive_mvs {
namespace {

int ParseInt(const char* name, const std::string& text, int lo, int hi) {
  size_t used = 0;
  long long v = 0;
  try {
    v = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || v < lo || v > hi) {
    throw std::invalid_argument(std::string(name) + "='" + text + "' is not an integer in " +
                                std::to_string(lo) + ".." + std::to_string(hi));
  }
  return static_cast<int>(v);
}

const char* Env(const char* name) {
  const char* v = std::getenv(name);
  return (v && *v) ? v : nullptr;
}

bool IsLoopback(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1";
}

}  // namespace

void DistributedOptions::Validate() const {
  if (world_size < 1 || world_size > 65536) {
    throw std::invalid_argument("world size " + std::to_string(world_size) + " must be 1..65536");
  }
  if (rank < 0 || rank >= world_size) {
    throw std::invalid_argument("rank " + std::to_string(rank) + " must be 0.." +
                                std::to_string(world_size - 1) + " (world size " +
                                std::to_string(world_size) + ")");
  }
  if (master_port < 1 || master_port > 65535) {
    throw std::invalid_argument("master port " + std::to_string(master_port) + " must be 1..65535");
  }
  if (master_addr.empty()) throw std::invalid_argument("master address is empty");
  if (!(timeout_seconds > 0) || timeout_seconds > 86400) {
    throw std::invalid_argument("timeout " + std::to_string(timeout_seconds) +
                                " s must be in (0, 86400]");
  }
}

DistributedOptions DistributedOptionsFromEnvironment(const DistributedOptions& defaults) {
  DistributedOptions o = defaults;
  if (const char* v = Env("WORLD_SIZE")) {
    o.world_size = ParseInt("WORLD_SIZE", v, 1, 65536);
  } else if (const char* n = Env("SLURM_NTASKS")) {
    o.world_size = ParseInt("SLURM_NTASKS", n, 1, 65536);
  }
  if (const char* v = Env("RANK")) {
    o.rank = ParseInt("RANK", v, 0, 65535);
  } else if (const char* p = Env("SLURM_PROCID")) {
    o.rank = ParseInt("SLURM_PROCID", p, 0, 65535);
  }
  if (const char* v = Env("MASTER_ADDR")) o.master_addr = v;
  if (const char* v = Env("MASTER_PORT")) o.master_port = ParseInt("MASTER_PORT", v, 1, 65535);
  if (const char* v = Env("GLOO_SOCKET_IFNAME")) o.interface = v;
  return o;
}

#ifdef AMVS_HAVE_C10D_GLOO

namespace {

// Ends the process, with the reason, unless Joined() comes (or the watchdog is destroyed)
// within `limit`: a program other than rank 0 that accepts connections on the port can keep a
// client's handshake waiting past every timeout of the store.
class RendezvousWatchdog {
 public:
  RendezvousWatchdog(std::chrono::milliseconds limit, const std::string& who,
                     const std::string& where, double timeout_seconds)
      : thread_([this, limit, who, where, timeout_seconds] {
          std::unique_lock<std::mutex> lock(mutex_);
          if (joined_cv_.wait_for(lock, limit, [&] { return joined_; })) return;
          std::cerr << "error: distributed training, " << who
                    << ": could not join the rendezvous at " << where << " within "
                    << timeout_seconds
                    << " s: the program listening there does not answer as rank 0 would. Check "
                       "that MASTER_ADDR and MASTER_PORT are rank 0's, and that no other "
                       "program uses the port (choose another MASTER_PORT)\n";
          std::cerr.flush();
          std::_Exit(3);
        }) {}
  ~RendezvousWatchdog() { Joined(); }

  void Joined() {
    if (!thread_.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      joined_ = true;
    }
    joined_cv_.notify_all();
    thread_.join();
  }

 private:
  std::mutex mutex_;
  std::condition_variable joined_cv_;
  bool joined_ = false;
  std::thread thread_;  // last: it starts once the members above exist
};

// The rendezvous: rank 0 serves the TCP store, the other ranks reach it.
c10::intrusive_ptr<c10d::Store> ConnectStore(const DistributedOptions& options,
                                             const std::string& who, const std::string& where,
                                             std::chrono::milliseconds timeout) {
  c10d::TCPStoreOptions so;
  so.port = static_cast<std::uint16_t>(options.master_port);
  so.isServer = options.rank == 0;
  so.numWorkers = static_cast<size_t>(options.world_size);
  so.waitWorkers = true;
  so.timeout = timeout;
  try {
    return c10::make_intrusive<c10d::TCPStore>(options.master_addr, so);
  } catch (const std::exception& e) {
    const std::string m = e.what();
    if (options.rank == 0 && m.find("Address already in use") != std::string::npos) {
      throw DistributedError(who + ": cannot serve the rendezvous on port " +
                             std::to_string(options.master_port) +
                             ": the port is in use (another run or program). Choose another "
                             "MASTER_PORT (--dist-port) for every rank");
    }
    if (options.rank == 0) {
      throw DistributedError(who + ": cannot serve the rendezvous at " + where + " (" + m +
                             "); check MASTER_ADDR and MASTER_PORT");
    }
    throw DistributedError(who + ": could not reach rank 0's rendezvous at " + where + " within " +
                           std::to_string(static_cast<int64_t>(options.timeout_seconds)) + " s (" +
                           m +
                           "). Is rank 0 running with the same MASTER_ADDR and "
                           "MASTER_PORT, and is the port reachable from here?");
  }
}

// The ranks' Gloo group, met through `store`, on the interface the options name (or loopback,
// or the default device).
c10::intrusive_ptr<c10d::ProcessGroupGloo> ConnectGroup(
    const c10::intrusive_ptr<c10d::Store>& store, const DistributedOptions& options,
    const std::string& who, const std::string& where, std::chrono::milliseconds timeout) {
  auto pg_options = c10d::ProcessGroupGloo::Options::create(timeout);
  if (!options.interface.empty()) {
    pg_options->devices.push_back(
        c10d::ProcessGroupGloo::createDeviceForInterface(options.interface));
  } else if (IsLoopback(options.master_addr)) {
    pg_options->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
  } else {
    pg_options->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
  }
  pg_options->threads = 2;
  try {
    return c10::make_intrusive<c10d::ProcessGroupGloo>(store, options.rank, options.world_size,
                                                       pg_options);
  } catch (const std::exception& e) {
    throw DistributedError(who + ": the ranks met at " + where +
                           " but could not connect to each other (" + e.what() +
                           "). On several hosts, set GLOO_SOCKET_IFNAME to the interface "
                           "they share");
  }
}

}  // namespace

struct Distributed::Group {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> pg;
};

Distributed::Distributed(const DistributedOptions& options)
    : options_(options), group_(std::make_unique<Group>()) {}

Distributed::~Distributed() = default;

std::unique_ptr<Distributed> Distributed::Connect(const DistributedOptions& options) {
  options.Validate();
  // Gloo writes to its peers' sockets: when a peer has died, the write must fail (EPIPE, then a
  // DistributedError naming the cause) instead of ending this process by SIGPIPE without a word.
  std::signal(SIGPIPE, SIG_IGN);
  std::unique_ptr<Distributed> d(new Distributed(options));
  const std::string where = options.master_addr + ":" + std::to_string(options.master_port);
  const std::string who =
      "rank " + std::to_string(options.rank) + " of " + std::to_string(options.world_size);
  const auto timeout =
      std::chrono::milliseconds(static_cast<int64_t>(options.timeout_seconds * 1000.0));
  // The store's wait and the group's connection may each take up to the timeout.
  RendezvousWatchdog watchdog(2 * timeout + std::chrono::seconds(10), who, where,
                              options.timeout_seconds);
  d->group_->store = ConnectStore(options, who, where, timeout);
  d->group_->pg = ConnectGroup(d->group_->store, options, who, where, timeout);
  watchdog.Joined();
  return d;
}

template <typename F>
void Distributed::Collective(const char* what, F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  try {
    f();
  } catch (const DistributedError&) {
    throw;
  } catch (const std::exception& e) {
    throw DistributedError(
        "rank " + std::to_string(rank()) + " of " + std::to_string(world_size()) + ": " + what +
        " with the other ranks failed (" + e.what() +
        "). Another rank has most likely stopped (crashed, killed or ended by an error: see "
        "its output) or the network between them failed, or a rank waited longer than the "
        "timeout of " +
        std::to_string(static_cast<int64_t>(options_.timeout_seconds)) + " s");
  }
  communication_seconds_ +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void Distributed::AllReduceSum(const std::vector<at::Tensor>& tensors) {
  if (tensors.empty()) return;
  std::vector<at::Tensor> flat;
  for (const at::Tensor& t : tensors) flat.push_back(t.detach().reshape({-1}));
  std::vector<at::Tensor> buffer{at::cat(flat)};
  Collective("all-reduce", [&] { group_->pg->allreduce(buffer)->wait(); });
  int64_t offset = 0;
  for (const at::Tensor& t : tensors) {
    const int64_t n = t.numel();
    at::NoGradGuard no_grad;
    t.detach().copy_(buffer[0].narrow(0, offset, n).view(t.sizes()));
    offset += n;
  }
}

namespace {
std::vector<double> Reduce(c10d::ProcessGroupGloo& pg, const std::vector<double>& values,
                           c10d::ReduceOp op) {
  std::vector<at::Tensor> t{at::tensor(values, at::kDouble)};
  c10d::AllreduceOptions o;
  o.reduceOp = op;
  pg.allreduce(t, o)->wait();
  const double* p = t[0].data_ptr<double>();
  return std::vector<double>(p, p + values.size());
}
}  // namespace

std::vector<double> Distributed::AllReduceSum(const std::vector<double>& values) {
  std::vector<double> out;
  if (values.empty()) return out;
  Collective("all-reduce", [&] { out = Reduce(*group_->pg, values, c10d::ReduceOp::SUM); });
  return out;
}

std::vector<double> Distributed::AllReduceMax(const std::vector<double>& values) {
  std::vector<double> out;
  if (values.empty()) return out;
  Collective("all-reduce", [&] { out = Reduce(*group_->pg, values, c10d::ReduceOp::MAX); });
  return out;
}

bool Distributed::Any(bool flag) { return AllReduceMax({flag ? 1.0 : 0.0})[0] > 0; }

void Distributed::Broadcast(const std::vector<at::Tensor>& tensors, int root) {
  // One buffer per dtype and device, so that few collectives carry everything.
  std::map<std::pair<int, std::string>, std::vector<at::Tensor>> groups;
  for (const at::Tensor& t : tensors) {
    if (t.numel() == 0) continue;
    groups[{static_cast<int>(t.scalar_type()), t.device().str()}].push_back(t);
  }
  for (auto& [key, members] : groups) {
    std::vector<at::Tensor> flat;
    for (const at::Tensor& t : members) flat.push_back(t.detach().reshape({-1}));
    std::vector<at::Tensor> buffer{at::cat(flat)};
    c10d::BroadcastOptions o;
    o.rootRank = root;
    Collective("broadcast", [&] { group_->pg->broadcast(buffer, o)->wait(); });
    int64_t offset = 0;
    at::NoGradGuard no_grad;
    for (const at::Tensor& t : members) {
      const int64_t n = t.numel();
      t.detach().copy_(buffer[0].narrow(0, offset, n).view(t.sizes()));
      offset += n;
    }
  }
}

void Distributed::Barrier() {
  Collective("barrier", [&] { group_->pg->barrier()->wait(); });
}

#else  // no c10d Gloo in this LibTorch

struct Distributed::Group {};
Distributed::Distributed(const DistributedOptions& options) : options_(options) {}
Distributed::~Distributed() = default;

std::unique_ptr<Distributed> Distributed::Connect(const DistributedOptions& options) {
  options.Validate();
  throw DistributedError(
      "this build of adaptive_mvs has no distributed training: it was built without c10d's "
      "Gloo backend (Debian: install libgloo-dev and rebuild; a LibTorch from pytorch.org "
      "ships it). Run with WORLD_SIZE unset or 1");
}
template <typename F>
void Distributed::Collective(const char*, F&&) {}
void Distributed::AllReduceSum(const std::vector<at::Tensor>&) {}
std::vector<double> Distributed::AllReduceSum(const std::vector<double>& v) { return v; }
std::vector<double> Distributed::AllReduceMax(const std::vector<double>& v) { return v; }
bool Distributed::Any(bool flag) { return flag; }
void Distributed::Broadcast(const std::vector<at::Tensor>&, int) {}
void Distributed::Barrier() {}

#endif

double Distributed::TakeCommunicationSeconds() {
  const double s = communication_seconds_;
  communication_seconds_ = 0;
  return s;
}

}  // namespace adaptive_mvs
