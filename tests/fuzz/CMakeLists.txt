# libFuzzer targets (clang only; deploy/fuzz.sh builds them in their own build folder with
# -fsanitize=fuzzer-no-link,address,undefined everywhere and runs each for a bounded time over
# its corpus in tests/fuzz/corpus/<name>).
foreach(name csv model batch)
  add_executable(${name}_fuzz ${name}_fuzz.cpp)
  target_link_libraries(${name}_fuzz PRIVATE attractor::core attractor::dds)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
endforeach()
