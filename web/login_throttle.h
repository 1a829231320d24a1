#pragma once
// Slows down password guessing. Three counts of failed logins in a row:
//  - per username, from any address: after `free_failures` further attempts for it wait;
//  - per client address, over any usernames: after `address_free_failures` (looser) further
//    attempts from it wait, except for usernames that logged in from that address within
//    `forget_after` (behind one proxy address a guesser does not lock out the clinic's users);
//  - per username at one address: what a success there takes back from the address's count.
// A wait doubles with each further failure, up to `max_wait`. An attempt is counted as a
// failure before its password is checked, in one transaction with the check of the waits
// (Attempt), so parallel guesses cannot all pass the check; a successful login then takes its
// failure back: it clears the username's count and its failures at that address (Succeeded).
// Refused attempts never reach the password check, so a guessing client also cannot make the
// station burn Argon2id time.
//
// The counts live in the catalogue (table login_failures), so restarting the station (or a
// crash) does not clear them; the times are wall-clock (system_clock) for that reason. A
// record is forgotten `forget_after` after its last failure or success once its wait is over.
//
//   LoginThrottle t(catalogue);
//   if (auto wait = t.Attempt(user, ip)) -> 429, Retry-After: *wait
//   if (ok) t.Succeeded(user, ip);   // a wrong password stays counted
#include <chrono>
#include <optional>
#include <string>

#include "catalogue/catalogue.h"

namespace hs::web {

struct LoginThrottleOptions {
  int free_failures = 5;                   // per username: failures in a row before the first wait
  std::chrono::seconds first_wait{30};     // after free_failures; doubles with each further failure
  std::chrono::seconds max_wait{15 * 60};
  int address_free_failures = 50;          // per client address, over any usernames
  std::chrono::hours forget_after{24};     // > 0: a record this old (since its last failure, wait over) is dropped
  void Check() const;                      // InputError naming the field
};

class LoginThrottle {
 public:
  using Clock = std::chrono::system_clock;  // wall clock: the stored waits must mean the same after a restart
  // `store` must outlive the throttle.
  explicit LoginThrottle(catalogue::Catalogue& store, LoginThrottleOptions options = {});

  // In one transaction: the time left to wait when an attempt for `username` from `address`
  // must be refused now (nothing counted), else the attempt counted as a failure (nullopt).
  std::optional<std::chrono::seconds> Attempt(const std::string& username, const std::string& address,
                                              Clock::time_point now = Clock::now());
  // The right password after Attempt: the username's count cleared, its failures at `address`
  // taken off the address's count, and the username known at the address from now on.
  void Succeeded(const std::string& username, const std::string& address, Clock::time_point now = Clock::now());

  // The parts of Attempt alone: the wait without counting, and counting without a check.
  // A stored wait longer than max_wait (the wall clock was set back) is cut to max_wait from now.
  std::optional<std::chrono::seconds> Refused(const std::string& username, const std::string& address,
                                              Clock::time_point now = Clock::now());
  void Failed(const std::string& username, const std::string& address, Clock::time_point now = Clock::now());

 private:
  std::optional<std::chrono::seconds> Wait(catalogue::LoginFailurePair& p, int64_t now_ms) const;
  void Count(catalogue::LoginFailures& record, int free_failures, int64_t now_ms) const;
  void CountAll(catalogue::LoginFailurePair& p, int64_t now_ms) const;
  catalogue::Catalogue& store_;
  LoginThrottleOptions options_;
};

}  // namespace hs::web
