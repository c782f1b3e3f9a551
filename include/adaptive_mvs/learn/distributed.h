// Data-parallel training across processes: one process of N ("rank" r of "world size" N), the
// ranks connected through torch.distributed's c10d (a TCPStore rendezvous at rank 0's address,
// then a Gloo process group: CPU and CUDA tensors over TCP). docs/TRAINING.md, section
// "Training on several processes", says how a run is split and what stays equal.
//
// Every call below is a collective: all ranks must make it, in the same order, or the ranks
// block until the timeout. A rank that has stopped (crashed, killed, its connection lost) makes
// the others' next collective throw DistributedError within the timeout, never hang.
#pragma once

#include <ATen/core/Tensor.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace adaptive_mvs {

// A collective failed or the rendezvous did not complete: another rank stopped, the network
// failed, or the rendezvous address is wrong or taken. The message says which and what to do.
class DistributedError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct DistributedOptions {
  int rank = 0;
  int world_size = 1;
  std::string master_addr = "127.0.0.1";  // rank 0's host: it serves the rendezvous store
  int master_port = 29500;
  // Seconds a rendezvous or a collective may wait for the other ranks before failing. It must
  // cover the longest stretch one rank can spend alone (nothing here: validation is shared too).
  double timeout_seconds = 300;
  // Network interface for the Gloo connections (GLOO_SOCKET_IFNAME); empty: the one that
  // master_addr (for 127.0.0.1: loopback) or this host's name resolves to.
  std::string interface;

  bool enabled() const { return world_size > 1; }
  // Throws std::invalid_argument naming the field (rank outside 0..world_size-1, port, ...).
  void Validate() const;
};

// The options from the environment that torchrun and Slurm set: RANK, WORLD_SIZE, MASTER_ADDR,
// MASTER_PORT (torchrun, or by hand), else SLURM_PROCID and SLURM_NTASKS (srun; MASTER_ADDR
// and MASTER_PORT must then still be exported), GLOO_SOCKET_IFNAME; `defaults` where unset.
// Malformed values throw std::invalid_argument naming the variable.
DistributedOptions DistributedOptionsFromEnvironment(const DistributedOptions& defaults = {});

class Distributed {
 public:
  // Joins the rendezvous and builds the process group. Throws DistributedError if it does not
  // complete within the timeout (rank 0 not running, a wrong address, the port used by another
  // program) or the port cannot be bound (rank 0). Sets SIGPIPE to be ignored for the process:
  // a write to a rank that died then fails with an error the collectives report (with the
  // default action the process would end silently, killed by the signal).
  static std::unique_ptr<Distributed> Connect(const DistributedOptions& options);
  ~Distributed();

  int rank() const { return options_.rank; }
  int world_size() const { return options_.world_size; }
  bool is_root() const { return options_.rank == 0; }
  const DistributedOptions& options() const { return options_; }

  // Sum over the ranks, in place. Floating tensors of one dtype and device; they are packed into
  // one buffer (one collective for all), so the result is the same bits on every rank.
  void AllReduceSum(const std::vector<at::Tensor>& tensors);
  // Element-wise sum and maximum over the ranks of a few numbers (flags, statistics).
  std::vector<double> AllReduceSum(const std::vector<double>& values);
  std::vector<double> AllReduceMax(const std::vector<double>& values);
  // Whether `flag` is true on any rank.
  bool Any(bool flag);
  // Rank `root`'s values into every rank's tensors, in place.
  void Broadcast(const std::vector<at::Tensor>& tensors, int root = 0);
  void Barrier();

  // Seconds spent in collectives since the last call (communication and waiting for the other
  // ranks), for the step log.
  double TakeCommunicationSeconds();

 private:
  struct Group;
  explicit Distributed(const DistributedOptions& options);
  // Runs one collective, turning Gloo's and c10d's errors into a DistributedError that names
  // `what`, this rank and the likely cause.
  template <typename F>
  void Collective(const char* what, F&& f);

  DistributedOptions options_;
  std::unique_ptr<Group> group_;
  double communication_seconds_ = 0;
};

}  // namespace adaptive_mvs
