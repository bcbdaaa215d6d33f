// dq cli: single key presses from the terminal, for the commands that drive a real rig (collect's
// episode keys, deploy's enable / stop key). Active only when stdin is a terminal: it is switched
// to non-canonical, no-echo mode for the object's life (restored by the destructor) and read
// without blocking. Not a terminal (a pipe, a test): inactive, every poll() returns 0.
#pragma once
#include <termios.h>
#include <unistd.h>

namespace dq::cli {

class TerminalKeys {
 public:
  TerminalKeys() {
    if (!isatty(STDIN_FILENO) || tcgetattr(STDIN_FILENO, &saved_) != 0) return;
    termios raw = saved_;
    raw.c_lflag &= ~static_cast<tcflag_t>(ICANON | ECHO);
    raw.c_cc[VMIN] = 0;
    raw.c_cc[VTIME] = 0;
    active_ = tcsetattr(STDIN_FILENO, TCSANOW, &raw) == 0;
  }
  ~TerminalKeys() {
    if (active_) tcsetattr(STDIN_FILENO, TCSANOW, &saved_);
  }
  TerminalKeys(const TerminalKeys&) = delete;
  TerminalKeys& operator=(const TerminalKeys&) = delete;
  bool active() const { return active_; }
  // The next key pressed, or 0 if none is waiting.
  char poll() {
    char c = 0;
    if (!active_ || read(STDIN_FILENO, &c, 1) != 1) return 0;
    return c;
  }

 private:
  termios saved_{};
  bool active_ = false;
};

}  // namespace dq::cli
