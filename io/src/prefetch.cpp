#include <hamilton/io/prefetch_impl.hpp>

namespace hamilton::io {

template class Prefetched<GyroReader, GyroSample>;
template class Prefetched<StarReader, StarExposure>;
template class Prefetched<TrackerAttitudeReader, TrackerAttitude>;
template class Prefetched<TruthReader, AttitudeSample>;

}  // namespace hamilton::io
