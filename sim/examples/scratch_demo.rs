use gazegrasp_core::grasp::GraspType;
use gazegrasp_sim::demo::*;
fn main() {
    for t in GraspType::ALL {
        match record(t) {
            Ok(r) => println!("{t:?} OK {} pts {} grasp {:?}", r.reason, r.cloud.len(), r.header.grasp.q),
            Err(e) => println!("{t:?} ERR {e}"),
        }
    }
}
