//! (to come)
type Error = Box<dyn std::error::Error + Send + Sync>;
#[derive(clap::Args, Clone, Debug)]
pub struct StationaryArgs {
    #[command(flatten)]
    pub common: super::Common,
}
pub fn run(_c: &StationaryArgs) -> Result<(), Error> {
    Err("not yet".into())
}
