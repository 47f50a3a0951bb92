#include "commands.hpp"

#include <fmt/core.h>

#include <exception>
#include <string>

int main(int argc, char** argv) {
  CLI::App app{"hamilton — spacecraft attitude estimation (quaternion core, MEKF/RTS smoother, batch solver)"};
  app.set_version_flag("--version", std::string("hamilton 0.1.0"));
  app.require_subcommand(1);
  app.footer("Example:\n  hamilton demo\n\nExit codes: 0 success, 1 bad input or failure, 2 bad usage.");

  hamilton::cli::Registry registry;
  hamilton::cli::add_demo(app, registry);
  hamilton::cli::add_point(app, registry);
  hamilton::cli::add_estimate(app, registry);
  hamilton::cli::add_evaluate(app, registry);
  hamilton::cli::add_simulate(app, registry);
  hamilton::cli::add_import(app, registry);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  for (const CLI::App* sub : app.get_subcommands()) {
    const auto it = registry.find(sub);
    if (it == registry.end()) continue;
    try {
      return it->second();
    } catch (const std::exception& e) {
      fmt::print(stderr, "hamilton {}: error: {}\n", sub->get_name(), e.what());
      return 1;
    }
  }
  return 2;
}
