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

// The wait in force for the records `p`, cut to max_wait from now (written before the wall
// clock went back); nullopt when there is none.
std::optional<std::chrono::seconds> LoginThrottle::Wait(catalogue::LoginFailurePair& p, int64_t now_ms) const {
  const int64_t forget_ms = std::chrono::milliseconds(options_.forget_after).count();
  const bool known_here = p.by_username_at_address.last_success_unix_ms > 0 &&
                          now_ms - p.by_username_at_address.last_success_unix_ms < forget_ms;
  int64_t until_ms = std::max(now_ms, p.by_username.refused_until_unix_ms);
  if (!known_here) until_ms = std::max(until_ms, p.by_address.refused_until_unix_ms);
  if (until_ms <= now_ms) return std::nullopt;
  const int64_t max_wait_ms = std::chrono::milliseconds(options_.max_wait).count();
  if (until_ms - now_ms > max_wait_ms) {
    until_ms = now_ms + max_wait_ms;
    for (catalogue::LoginFailures* r : {&p.by_username, &p.by_address})
      r->refused_until_unix_ms = std::min(r->refused_until_unix_ms, until_ms);
  }
  return std::chrono::ceil<std::chrono::seconds>(std::chrono::milliseconds(until_ms - now_ms));
}

std::optional<std::chrono::seconds> LoginThrottle::Refused(const std::string& username, const std::string& address,
                                                           Clock::time_point now) {
  std::optional<std::chrono::seconds> wait;
  store_.UpdateLoginFailures(username, address, [&](catalogue::LoginFailurePair& p) { wait = Wait(p, UnixMs(now)); });
  return wait;
}

void LoginThrottle::Count(catalogue::LoginFailures& r, int free_failures, int64_t now_ms) const {
  ++r.failures;
  r.last_failure_unix_ms = now_ms;
  if (r.failures < free_failures) return;
  const int doublings = std::min(r.failures - free_failures, 20);
  const auto wait = std::min<std::chrono::seconds>(options_.first_wait * (1LL << doublings), options_.max_wait);
  r.refused_until_unix_ms = now_ms + std::chrono::milliseconds(wait).count();
}

void LoginThrottle::CountAll(catalogue::LoginFailurePair& p, int64_t now_ms) const {
  Count(p.by_username, options_.free_failures, now_ms);
  Count(p.by_address, options_.address_free_failures, now_ms);
  ++p.by_username_at_address.failures;  // no wait of its own: what a success takes off the address's count
  p.by_username_at_address.last_failure_unix_ms = now_ms;
}

void LoginThrottle::Failed(const std::string& username, const std::string& address, Clock::time_point now) {
  const int64_t now_ms = UnixMs(now);
  store_.ForgetLoginFailures(now_ms - std::chrono::milliseconds(options_.forget_after).count());
  store_.UpdateLoginFailures(username, address, [&](catalogue::LoginFailurePair& p) { CountAll(p, now_ms); });
}

std::optional<std::chrono::seconds> LoginThrottle::Attempt(const std::string& username, const std::string& address,
                                                           Clock::time_point now) {
  const int64_t now_ms = UnixMs(now);
  store_.ForgetLoginFailures(now_ms - std::chrono::milliseconds(options_.forget_after).count());
  std::optional<std::chrono::seconds> wait;
  store_.UpdateLoginFailures(username, address, [&](catalogue::LoginFailurePair& p) {
    wait = Wait(p, now_ms);
    if (!wait) CountAll(p, now_ms);  // reserved before the password check: parallel guesses see it
  });
  return wait;
}

void LoginThrottle::Succeeded(const std::string& username, const std::string& address, Clock::time_point now) {
  store_.UpdateLoginFailures(username, address, [&](catalogue::LoginFailurePair& p) {
    p.by_username = {};
    catalogue::LoginFailures& here = p.by_username_at_address;
    p.by_address.failures = std::max(0, p.by_address.failures - here.failures);
    if (p.by_address.failures < options_.address_free_failures) p.by_address.refused_until_unix_ms = 0;
    if (p.by_address.failures == 0) p.by_address = {};
    here = {.last_success_unix_ms = UnixMs(now)};
  });
}

}  // namespace hs::web
