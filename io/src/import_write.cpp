// Writing an imported dataset: through the dataset writers (stage_dataset), all files or none.
#include <hamilton/io/import.hpp>

#include <hamilton/io/atomic_file.hpp>

namespace hamilton::io {

void write_imported(const std::filesystem::path& dir, const ImportedDataset& data) {
  OutputSet outputs;
  stage_dataset(outputs, dir, data.info, data.gyro, {}, data.attitudes);
  outputs.commit_all();
}

}  // namespace hamilton::io
