#include "web/login_throttle.h"

#include <algorithm>

#include "core/error.h"

namespace hs::web {

void LoginThrottleOptions::Check() const {
  if (free_failures < 1) throw InputError(Concat("login throttle: free_failures must be >= 1 (got ", free_failures, ")"));
  if (address_free_failures < 1)
    throw InputError(Concat("login throttle: address_free_failures must be >= 1 (got ", address_free_failures, ")"));
  if (first_wait.count() < 1) throw InputError("login throttle: first_wait must be >= 1 s");
  if (max_wait < first_wait) throw InputError("login throttle: max_wait must be >= first_wait");
}

LoginThrottle::LoginThrottle(LoginThrottleOptions options) : options_(options) { options_.Check(); }

std::optional<std::chrono::seconds> LoginThrottle::Refused(const std::string& username, const std::string& address,
                                                           Clock::time_point now) {
  std::lock_guard lock(mutex_);
  Clock::time_point until = now;
  if (auto it = by_username_.find(username); it != by_username_.end()) until = std::max(until, it->second.until);
  if (auto it = by_address_.find(address); it != by_address_.end()) until = std::max(until, it->second.until);
  if (until <= now) return std::nullopt;
  return std::chrono::ceil<std::chrono::seconds>(until - now);
}

void LoginThrottle::Count(Record& r, int free_failures, Clock::time_point now) const {
  ++r.failures;
  if (r.failures < free_failures) return;
  const int doublings = std::min(r.failures - free_failures, 20);
  const auto wait = std::min<std::chrono::seconds>(options_.first_wait * (1LL << doublings), options_.max_wait);
  r.until = now + wait;
}

void LoginThrottle::Failed(const std::string& username, const std::string& address, Clock::time_point now) {
  std::lock_guard lock(mutex_);
  Count(by_username_[username], options_.free_failures, now);
  Count(by_address_[address], options_.address_free_failures, now);
}

void LoginThrottle::Succeeded(const std::string& username) {
  std::lock_guard lock(mutex_);
  by_username_.erase(username);
}

}  // namespace hs::web
