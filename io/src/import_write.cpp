// Writing an imported dataset: through the dataset writers (stage_dataset), all files or none.
#include <hamilton/io/import.hpp>

#include <stdexcept>

namespace hamilton::io {

void write_imported(const std::filesystem::path&, const ImportedDataset&) {
  // Until io has tracker_attitudes.csv (branch att-io), there is no file to write the attitudes to.
  throw std::logic_error("writing tracker_attitudes.csv is not available in this build");
}

}  // namespace hamilton::io
