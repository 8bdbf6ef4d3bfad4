#pragma once
// The console's static files, compiled in (assets.cpp).
namespace attractor::web {
extern const char* const kConsoleCss;
extern const char* const kConsoleJs;
}  // namespace attractor::web
