// The f16 text of precision.wgsl (see there): 16-bit activations, which needs
// wgpu::Features::SHADER_F16 on the device. Included first, as `enable` precedes
// every declaration.
enable f16;
alias st = f16;
