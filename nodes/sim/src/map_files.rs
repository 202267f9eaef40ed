//! The simulator's map files: reading a Nav2 map (YAML and image) from disk and writing
//! one, beside the adapter so that the core ([`crate::core::map`], [`crate::core::worlds`])
//! only parses and renders bytes it is given.

use std::path::{Path, PathBuf};

use crate::core::map::{LoadedMap, MapError, MapExtras, MapMeta, OccupancyGrid};
use crate::core::worlds::{GeneratedWorld, World, generate_all};

/// Loads a Nav2 map from its YAML file (the image relative to the YAML's folder).
pub fn load_map(yaml_path: impl AsRef<Path>) -> Result<LoadedMap, MapError> {
    let yaml_path = yaml_path.as_ref();
    let text = std::fs::read_to_string(yaml_path).map_err(|source| MapError::ReadYaml {
        path: yaml_path.to_path_buf(),
        source,
    })?;
    let file = yaml_path.display().to_string();
    let base = yaml_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let meta = MapMeta::parse(&text, &file, &base)?;
    let bytes = match std::fs::read(&meta.image_path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(MapError::ImageNotFound {
                file,
                image: meta.image.clone(),
                path: meta.image_path.clone(),
            });
        }
        Err(e) => {
            return Err(MapError::ImageUnreadable {
                file,
                path: meta.image_path.clone(),
                source: image::ImageError::IoError(e),
            });
        }
    };
    let grid = OccupancyGrid::from_image_bytes(&bytes, &meta, &file)?;
    Ok(LoadedMap { meta, grid })
}

impl OccupancyGrid {
    /// Writes `<dir>/<stem>.pgm` and `<dir>/<stem>.yaml` (Nav2 format). Returns the paths
    /// (yaml, pgm).
    pub fn write_nav2(
        &self,
        dir: impl AsRef<Path>,
        stem: &str,
        extras: &MapExtras,
    ) -> Result<(PathBuf, PathBuf), MapError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|source| MapError::Write {
            path: dir.to_path_buf(),
            source,
        })?;
        let pgm_name = format!("{stem}.pgm");
        let pgm = dir.join(&pgm_name);
        let yaml = dir.join(format!("{stem}.yaml"));
        std::fs::write(&pgm, self.to_pgm()).map_err(|source| MapError::Write {
            path: pgm.clone(),
            source,
        })?;
        std::fs::write(&yaml, self.to_yaml(&pgm_name, extras)).map_err(|source| {
            MapError::Write {
                path: yaml.clone(),
                source,
            }
        })?;
        Ok((yaml, pgm))
    }
}

impl World {
    /// Loads a Nav2 map YAML from disk.
    pub fn load(path: impl AsRef<Path>) -> Result<World, MapError> {
        let path = path.as_ref();
        let loaded = load_map(path)?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "map".into());
        Ok(World::from_loaded(
            &name,
            path.display().to_string(),
            loaded,
        ))
    }

    /// A path ending in `.yaml` / `.yml` loads from disk; anything else is a built-in name.
    pub fn resolve(name_or_path: &str) -> Result<World, MapError> {
        let lower = name_or_path.to_ascii_lowercase();
        if lower.ends_with(".yaml") || lower.ends_with(".yml") {
            World::load(name_or_path)
        } else {
            World::builtin(name_or_path)
        }
    }
}

impl GeneratedWorld {
    /// Writes `<dir>/<name>.yaml` and `.pgm`.
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<(PathBuf, PathBuf), MapError> {
        self.grid.write_nav2(dir, self.name, &self.extras)
    }
}

/// Writes every built-in world into `dir` (what `configs/worlds/` holds). Returns the
/// YAML paths.
pub fn write_builtin_worlds(dir: impl AsRef<Path>) -> Result<Vec<PathBuf>, MapError> {
    generate_all()
        .iter()
        .map(|g| g.write(dir.as_ref()).map(|(yaml, _)| yaml))
        .collect()
}
