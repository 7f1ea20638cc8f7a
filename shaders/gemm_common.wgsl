// Shared by the GEMM conv files (conv_gemm.wgsl, conv_gemm_rows.wgsl): the register
// tile's update. The includer declares the private accumulators
// `acc: array<vec4<f32>, 8>`, the workgroup weight tile `b_s: array<f32, N>` and the
// overrides WN (invocations across the columns) and TN (columns per invocation).

// acc[j] += a x B(k, tn + j WN) for the TN columns; `b` indexes B(k, tn) in b_s.
fn mma_cols(a: vec4<f32>, b: u32) {
    acc[0] += a * b_s[b];
    if (TN > 1u) {
        acc[1] += a * b_s[b + WN];
    }
    if (TN > 2u) {
        acc[2] += a * b_s[b + 2u * WN];
        acc[3] += a * b_s[b + 3u * WN];
    }
    if (TN > 4u) {
        acc[4] += a * b_s[b + 4u * WN];
        acc[5] += a * b_s[b + 5u * WN];
        acc[6] += a * b_s[b + 6u * WN];
        acc[7] += a * b_s[b + 7u * WN];
    }
}
