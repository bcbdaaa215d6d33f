// trainers: data parallelism for `dq train` across processes and machines (MPI).
//
//   mpirun -np 4 dq train --data D --hand code --quant Q --out RUN
//
// Every rank builds the same model from the same seed, so the weights start equal. Each
// global batch (train.batch_size samples, in the order one process would use) is split
// between the ranks, sample by sample (rank r takes positions r, r + N, ...); each rank reads,
// augments and encodes only its share. Per-sample randomness (policy/sample_streams.h),
// batch norm synchronised over the ranks (policy::BatchNormSync) and a loss weighted by each
// rank's share make the gradients summed with MPI_Allreduce equal to one process's gradient
// for the whole batch; every rank then takes the same optimiser step. Only rank 0 writes the
// run folder and logs progress. A rank whose share of a (short, final) batch is empty still
// takes part with one sample at zero weight, so the collective calls always match.
//
// Without an MPI launcher (no OMPI_COMM_WORLD_SIZE / PMI_SIZE / PMIX_RANK in the environment)
// MPI is never initialised and the world is this one process.
#pragma once
#include "core/comm.h"

namespace dq::trainers {

using dq::Comm;  // lib/core/comm.h: the job's processes (moved there so deploy/ can use it)

}  // namespace dq::trainers
