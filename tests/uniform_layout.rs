//! Every kernel descriptor (`plan::kernels`) against its WGSL, reflected with naga: the
//! uniform struct's name, size and every field's name and byte offset match the Rust
//! mirror; the bindings the entry point uses are exactly the descriptor's (names and
//! numbers); the override constants it sets exist. A drift here used to surface as a
//! wrong golden three layers later (or a bind group error at plan time).

use std::collections::BTreeMap;

use atppnet::gpu::shaders;
use atppnet::plan::kernels::{KernelForm, UniformLayout};

struct Reflected {
    module: naga::Module,
    info: naga::valid::ModuleInfo,
}

fn reflect(file: &str) -> Reflected {
    let src = shaders::source(file).unwrap();
    let module = shaders::validate(file, &src).unwrap();
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap();
    Reflected { module, info }
}

/// `binding -> (variable name, type)` of every global the entry point uses.
fn used_bindings(r: &Reflected, entry: &str) -> BTreeMap<u32, (String, naga::Handle<naga::Type>)> {
    let idx = r
        .module
        .entry_points
        .iter()
        .position(|e| e.name == entry)
        .unwrap_or_else(|| panic!("no entry point {entry}"));
    let uses = r.info.get_entry_point(idx);
    let mut out = BTreeMap::new();
    for (h, var) in r.module.global_variables.iter() {
        let (Some(b), false) = (&var.binding, uses[h].is_empty()) else {
            continue;
        };
        assert_eq!(b.group, 0, "{entry}: group {}", b.group);
        let name = var.name.clone().unwrap_or_default();
        out.insert(b.binding, (name, var.ty));
    }
    out
}

fn wgsl_layout(module: &naga::Module, ty: naga::Handle<naga::Type>) -> UniformLayout {
    let t = &module.types[ty];
    let naga::TypeInner::Struct { members, span } = &t.inner else {
        panic!("uniform of type {:?} is not a struct", t.name);
    };
    // The Rust side has &'static str names; leak the few reflected ones for the compare.
    let leak = |s: &str| -> &'static str { Box::leak(s.to_string().into_boxed_str()) };
    UniformLayout {
        wgsl: leak(t.name.as_deref().unwrap_or("")),
        size: *span as usize,
        fields: members
            .iter()
            .map(|m| (leak(m.name.as_deref().unwrap_or("")), m.offset as usize))
            .collect(),
    }
}

#[test]
fn every_kernel_matches_its_wgsl() {
    let mut cache: BTreeMap<&str, Reflected> = BTreeMap::new();
    for form in KernelForm::ALL {
        let d = form.desc();
        let r = cache.entry(d.file).or_insert_with(|| reflect(d.file));
        let mut used = used_bindings(r, d.entry);
        let Some((uname, uty)) = used.remove(&d.uniform_binding) else {
            panic!("{form:?}: no uniform at binding {}", d.uniform_binding);
        };
        let rust = (d.uniform)();
        let wgsl = wgsl_layout(&r.module, uty);
        assert_eq!(rust, wgsl, "{form:?} ({}:{}, `{uname}`)", d.file, d.entry);
        let want: BTreeMap<u32, &str> = d.bindings.iter().map(|(n, b)| (*b, *n)).collect();
        let got: BTreeMap<u32, &str> = used.iter().map(|(b, (n, _))| (*b, n.as_str())).collect();
        assert_eq!(want, got, "{form:?} ({}:{}) bindings", d.file, d.entry);
        for o in d.overrides {
            assert!(
                r.module
                    .overrides
                    .iter()
                    .any(|(_, v)| v.name.as_deref() == Some(*o)),
                "{form:?}: no override {o} in {}",
                d.file
            );
        }
    }
}

#[test]
fn a_field_out_of_place_is_caught() {
    // The comparison itself: swapping two fields of the reflected layout must differ.
    let d = KernelForm::Conv.desc();
    let mut l = (d.uniform)();
    assert!(l.fields.len() > 2);
    l.fields.swap(0, 1);
    assert_ne!(l, (d.uniform)());
}

#[test]
fn descriptor_rows_are_distinct() {
    // Guard for the descriptor table: each form's entry exists and is distinct
    // (file, entry, packing) -- two rows may share an entry only as different packings.
    let mut seen = std::collections::HashSet::new();
    for form in KernelForm::ALL {
        let d = form.desc();
        assert!(
            seen.insert((d.file, d.entry, format!("{:?}", d.packing))),
            "{form:?}"
        );
    }
}
