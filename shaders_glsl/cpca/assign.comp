// k-means assignment: each row's nearest centre by squared Euclidean distance, ties to the
// lowest centre index. Rows × centres distances are computed in CPCA_TILE² tiles, the row and
// centre values staged in shared memory, as direct sums Σ(x − c)² (no ‖x‖² − 2x·c + ‖c‖²
// cancellation), in f32.
#version 460
layout(local_size_x = CPCA_TILE, local_size_y = CPCA_TILE) in;

layout(set = 0, binding = 0, std430) readonly buffer Data { float data[]; };       // rows × dims
layout(set = 0, binding = 1, std430) readonly buffer Centres { float centres[]; }; // clusters × dims
layout(set = 0, binding = 2, std430) writeonly buffer Ids { uint ids[]; };         // rows
layout(set = 0, binding = 3, std430) writeonly buffer Dist { float dist[]; };      // rows

layout(push_constant) uniform Push {
    uint rows;
    uint dims;
    uint clusters;
} pc;

shared float row_tile[CPCA_TILE][CPCA_TILE + 1u];
shared float centre_tile[CPCA_TILE][CPCA_TILE + 1u];
shared float dist_tile[CPCA_TILE][CPCA_TILE + 1u];

void main() {
    uint lx = gl_LocalInvocationID.x; // centre within the tile (and dimension when loading)
    uint ly = gl_LocalInvocationID.y; // row within the tile
    uint row = gl_WorkGroupID.x * CPCA_TILE + ly;
    float best = 1.0 / 0.0;
    uint best_id = 0u;
    for (uint c0 = 0u; c0 < pc.clusters; c0 += CPCA_TILE) {
        float acc = 0.0;
        for (uint d0 = 0u; d0 < pc.dims; d0 += CPCA_TILE) {
            uint d = d0 + lx;
            row_tile[ly][lx] = (row < pc.rows && d < pc.dims) ? data[row * pc.dims + d] : 0.0;
            uint centre = c0 + ly;
            centre_tile[ly][lx] =
                (centre < pc.clusters && d < pc.dims) ? centres[centre * pc.dims + d] : 0.0;
            barrier();
            float partial = 0.0;
            for (uint l = 0u; l < CPCA_TILE; ++l) {
                float diff = row_tile[ly][l] - centre_tile[lx][l];
                partial += diff * diff;
            }
            acc += partial;
            barrier();
        }
        dist_tile[ly][lx] = acc;
        barrier();
        if (lx == 0u) {
            for (uint l = 0u; l < CPCA_TILE && c0 + l < pc.clusters; ++l) {
                if (dist_tile[ly][l] < best) {
                    best = dist_tile[ly][l];
                    best_id = c0 + l;
                }
            }
        }
        barrier();
    }
    if (lx == 0u && row < pc.rows) {
        ids[row] = best_id;
        dist[row] = best;
    }
}
