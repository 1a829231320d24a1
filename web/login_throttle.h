#pragma once
// Slows down password guessing: after `free_failures` failed logins in a row for a
// username (or from one client address), further attempts are refused until a wait
// has passed that doubles with each further failure, up to `max_wait`. A successful
// login clears the username's count. Refused attempts never reach the password check,
// so a guessing client also cannot make the station burn Argon2id time.
//
//   LoginThrottle t;
//   if (auto wait = t.Refused(user, ip)) -> 429, Retry-After: *wait
//   ok ? t.Succeeded(user) : t.Failed(user, ip);
#include <chrono>
#include <map>
#include <mutex>
#include <optional>
#include <string>

namespace hs::web {

struct LoginThrottleOptions {
  int free_failures = 5;                   // failures in a row before the first wait
  std::chrono::seconds first_wait{30};     // after free_failures; doubles with each further failure
  std::chrono::seconds max_wait{15 * 60};
  int address_free_failures = 20;          // per client address, over any usernames
  void Check() const;                      // InputError naming the field
};

class LoginThrottle {
 public:
  using Clock = std::chrono::steady_clock;
  explicit LoginThrottle(LoginThrottleOptions options = {});

  // The time left to wait when an attempt for `username` from `address` must be refused now.
  std::optional<std::chrono::seconds> Refused(const std::string& username, const std::string& address,
                                              Clock::time_point now = Clock::now());
  void Failed(const std::string& username, const std::string& address, Clock::time_point now = Clock::now());
  void Succeeded(const std::string& username);

 private:
  struct Record {
    int failures = 0;
    Clock::time_point until{};  // refused before this
  };
  void Count(Record& r, int free_failures, Clock::time_point now) const;
  LoginThrottleOptions options_;
  std::mutex mutex_;
  std::map<std::string, Record> by_username_, by_address_;
};

}  // namespace hs::web
