#include "web/login_throttle.h"

#include <algorithm>

#include "core/error.h"

namespace hs::web {
namespace {

int64_t UnixMs(LoginThrottle::Clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
}

}  // namespace

void LoginThrottleOptions::Check() const {
  if (free_failures < 1) throw InputError(Concat("login throttle: free_failures must be >= 1 (got ", free_failures, ")"));
  if (address_free_failures < 1)
    throw InputError(Concat("login throttle: address_free_failures must be >= 1 (got ", address_free_failures, ")"));
  if (first_wait.count() < 1) throw InputError("login throttle: first_wait must be >= 1 s");
  if (max_wait < first_wait) throw InputError("login throttle: max_wait must be >= first_wait");
  if (forget_after.count() < 1) throw InputError("login throttle: forget_after must be >= 1 h");
}

LoginThrottle::LoginThrottle(catalogue::Catalogue& store, LoginThrottleOptions options) : store_(store), options_(options) {
  options_.Check();
}

std::optional<std::chrono::seconds> LoginThrottle::Refused(const std::string& username, const std::string& address,
                                                           Clock::time_point now) {
  const int64_t now_ms = UnixMs(now);
  const catalogue::LoginFailurePair p = store_.FindLoginFailures(username, address);
  int64_t until_ms = std::max({now_ms, p.by_username.refused_until_unix_ms, p.by_address.refused_until_unix_ms});
  if (until_ms <= now_ms) return std::nullopt;
  const int64_t max_wait_ms = std::chrono::milliseconds(options_.max_wait).count();
  if (until_ms - now_ms > max_wait_ms) {  // written before the wall clock went back
    until_ms = now_ms + max_wait_ms;
    store_.UpdateLoginFailures(username, address, [until_ms](catalogue::LoginFailurePair& q) {
      for (catalogue::LoginFailures* r : {&q.by_username, &q.by_address})
        r->refused_until_unix_ms = std::min(r->refused_until_unix_ms, until_ms);
    });
  }
  return std::chrono::ceil<std::chrono::seconds>(std::chrono::milliseconds(until_ms - now_ms));
}

void LoginThrottle::Count(catalogue::LoginFailures& r, int free_failures, int64_t now_ms) const {
  ++r.failures;
  r.last_failure_unix_ms = now_ms;
  if (r.failures < free_failures) return;
  const int doublings = std::min(r.failures - free_failures, 20);
  const auto wait = std::min<std::chrono::seconds>(options_.first_wait * (1LL << doublings), options_.max_wait);
  r.refused_until_unix_ms = now_ms + std::chrono::milliseconds(wait).count();
}

void LoginThrottle::Failed(const std::string& username, const std::string& address, Clock::time_point now) {
  const int64_t now_ms = UnixMs(now);
  store_.ForgetLoginFailures(now_ms - std::chrono::milliseconds(options_.forget_after).count());
  store_.UpdateLoginFailures(username, address, [&](catalogue::LoginFailurePair& p) {
    Count(p.by_username, options_.free_failures, now_ms);
    Count(p.by_address, options_.address_free_failures, now_ms);
  });
}

void LoginThrottle::Succeeded(const std::string& username) { store_.ClearLoginFailures(username); }

}  // namespace hs::web
