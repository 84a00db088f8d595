//! The parts of one session's recording: a recorder that `up` restarts goes on in the next
//! part, `<name>.1.mcap`, `<name>.2.mcap`, ... beside the first, `<name>.mcap`. Every reader
//! takes the first part and finds the rest.

use std::path::{Path, PathBuf};

/// The path of part `n` (1, 2, ...) of the session whose first part is `first`: `run.mcap` ->
/// `run.1.mcap`; part 0 is `first` itself.
pub fn part_path(first: &Path, n: u32) -> PathBuf {
    if n == 0 {
        return first.to_path_buf();
    }
    let stem = first
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match first.extension() {
        Some(ext) => format!("{stem}.{n}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{n}"),
    };
    first.with_file_name(name)
}

/// The parts of the session whose first part is `first`, in order: `first`, then each
/// `part_path(first, n)` for n = 1, 2, ... while `exists` says it is there.
pub fn session_parts(first: &Path, exists: impl Fn(&Path) -> bool) -> Vec<PathBuf> {
    let mut parts = vec![first.to_path_buf()];
    for n in 1.. {
        let p = part_path(first, n);
        if !exists(&p) {
            break;
        }
        parts.push(p);
    }
    parts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_numbered_beside_the_first() {
        let first = Path::new("recordings/spir-2026.mcap");
        assert_eq!(part_path(first, 0), first);
        assert_eq!(
            part_path(first, 1),
            Path::new("recordings/spir-2026.1.mcap")
        );
        assert_eq!(
            part_path(first, 12),
            Path::new("recordings/spir-2026.12.mcap")
        );
        assert_eq!(part_path(Path::new("run"), 2), Path::new("run.2"));
        let there = [
            part_path(first, 1),
            part_path(first, 2),
            part_path(first, 4),
        ];
        let parts = session_parts(first, |p| there.iter().any(|t| t == p));
        assert_eq!(
            parts,
            vec![first.to_path_buf(), there[0].clone(), there[1].clone()],
            "up to the first gap"
        );
    }
}
