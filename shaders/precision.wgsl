// The activation element type `st` of the kernels that include this file first: f32
// here; the registry substitutes precision_f16.wgsl at Precision::F16 (plan's
// --precision f16). Kernels load `f32(x[i])`, store `st(v)` and accumulate in f32.
alias st = f32;
