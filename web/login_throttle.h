#pragma once
// Slows down password guessing: after `free_failures` failed logins in a row for a
// username (or from one client address), further attempts are refused until a wait
// has passed that doubles with each further failure, up to `max_wait`. A successful
// login clears the username's count. Refused attempts never reach the password check,
// so a guessing client also cannot make the station burn Argon2id time.
//
// The counts live in the catalogue (table login_failures), so restarting the station
// (or a crash) does not clear them; the times are wall-clock (system_clock) for that
// reason. A record is forgotten `forget_after` after its last failure once its wait is over.
//
//   LoginThrottle t(catalogue);
//   if (auto wait = t.Refused(user, ip)) -> 429, Retry-After: *wait
//   ok ? t.Succeeded(user) : t.Failed(user, ip);
#include <chrono>
#include <optional>
#include <string>

#include "catalogue/catalogue.h"

namespace hs::web {

struct LoginThrottleOptions {
  int free_failures = 5;                   // failures in a row before the first wait
  std::chrono::seconds first_wait{30};     // after free_failures; doubles with each further failure
  std::chrono::seconds max_wait{15 * 60};
  int address_free_failures = 20;          // per client address, over any usernames
  std::chrono::hours forget_after{24};     // > 0: a record this old (since its last failure, wait over) is dropped
  void Check() const;                      // InputError naming the field
};

class LoginThrottle {
 public:
  using Clock = std::chrono::system_clock;  // wall clock: the stored waits must mean the same after a restart
  // `store` must outlive the throttle.
  explicit LoginThrottle(catalogue::Catalogue& store, LoginThrottleOptions options = {});

  // The time left to wait when an attempt for `username` from `address` must be refused now.
  // A stored wait longer than max_wait (the wall clock was set back) is cut to max_wait from now.
  std::optional<std::chrono::seconds> Refused(const std::string& username, const std::string& address,
                                              Clock::time_point now = Clock::now());
  void Failed(const std::string& username, const std::string& address, Clock::time_point now = Clock::now());
  void Succeeded(const std::string& username);

 private:
  void Count(catalogue::LoginFailures& record, int free_failures, int64_t now_ms) const;
  catalogue::Catalogue& store_;
  LoginThrottleOptions options_;
};

}  // namespace hs::web
