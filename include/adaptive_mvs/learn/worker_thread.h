// What the pipeline's two workers (inference, adaptation) set up for themselves: a CPU priority
// (the adaptation worker yields the cores to inference) and, on CUDA, a stream of their own, so
// that an adaptation step and a forward pass run side by side on the GPU rather than one after
// the other on the default stream. Header-only; c10 only (no CUDA headers): the stream comes
// from whatever device backend the LibTorch build registered, so the same code builds against
// Debian's CPU LibTorch and a CUDA one.
#pragma once

#include <c10/core/Device.h>
#include <c10/core/Stream.h>
#include <c10/core/StreamGuard.h>
#include <c10/core/impl/VirtualGuardImpl.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

namespace adaptive_mvs {

// Raises the calling thread's nice value by `increment` (Linux schedules threads one by one, so
// this leaves the process's other threads as they are); 0 does nothing. Returns "" or why it
// failed (an unprivileged process may raise its niceness, never lower it).
inline std::string NiceCallingThread(int increment) {
  if (increment == 0) return "";
  const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
  errno = 0;
  const int current = ::getpriority(PRIO_PROCESS, tid);
  if (current == -1 && errno != 0) return std::string("getpriority: ") + std::strerror(errno);
  if (::setpriority(PRIO_PROCESS, tid, current + increment) != 0) {
    return "setpriority(" + std::to_string(current + increment) + "): " + std::strerror(errno);
  }
  return "";
}

// Makes a stream from the device's pool the calling thread's current stream for this object's
// lifetime (CUDA); nothing on the CPU. Construct it first thing in the worker thread.
class WorkerStream {
 public:
  explicit WorkerStream(const c10::Device& device) {
    if (device.is_cuda()) {
      const c10::impl::VirtualGuardImpl impl(device.type());
      guard_.reset_stream(impl.getStreamFromGlobalPool(device));
    }
  }
  // The stream in use, if any.
  bool active() const { return guard_.current_stream().has_value(); }
  std::string name() const {
    const auto s = guard_.current_stream();
    return s ? "stream " + std::to_string(s->id()) + " on " + s->device().str() : "none";
  }

 private:
  c10::OptionalStreamGuard guard_;
};

// Waits for everything queued on the calling thread's current stream of `device` (CUDA; nothing
// on the CPU). Call it before handing tensors made on this thread to another worker, and after
// reading another worker's tensors that it may free: the caching allocator may reuse memory on
// the stream that allocated it as soon as the last reference goes.
inline void SynchronizeCurrentStream(const c10::Device& device) {
  if (!device.is_cuda()) return;
  const c10::impl::VirtualGuardImpl impl(device.type());
  impl.getStream(device).synchronize();
}

}  // namespace adaptive_mvs
