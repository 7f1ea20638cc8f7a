// Morton codes shared by the Chamfer kernels (chamfer_sort.wgsl sorts points by them,
// chamfer_query.wgsl locates a query's cell): a 10-bit coordinate spread to every third
// bit, so three of them interleave into a 30-bit key.

fn spread10(v: u32) -> u32 {
    var x = v & 0x3ffu;
    x = (x | (x << 16u)) & 0x030000ffu;
    x = (x | (x << 8u)) & 0x0300f00fu;
    x = (x | (x << 4u)) & 0x030c30c3u;
    x = (x | (x << 2u)) & 0x09249249u;
    return x;
}
