// attractorctl: command-line front end (subcommands are added in commands_*.cpp).
#include <cstdio>

int main() {
  std::puts("attractorctl: no commands yet");
  return 0;
}
