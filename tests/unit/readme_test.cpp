// The README's copy of the minimal controller example is the compiled file's.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

namespace {

std::string Read(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

TEST(Readme, ShowsTheMinimalControllerAsCompiled) {
  const std::string readme = Read(std::string(ATTRACTOR_SOURCE_DIR) + "/README.md");
  const std::string example =
      Read(std::string(ATTRACTOR_SOURCE_DIR) + "/client/examples/minimal_controller.cpp");
  ASSERT_FALSE(readme.empty());
  const std::size_t main_at = example.find("int main(");
  ASSERT_NE(main_at, std::string::npos);
  const std::string body = example.substr(main_at);
  EXPECT_NE(readme.find("```cpp\n" + body + "```"), std::string::npos)
      << "README.md's copy of client/examples/minimal_controller.cpp (from int main) differs "
         "from the file: paste the file's main() into the README";
}

}  // namespace
