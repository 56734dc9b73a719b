use serde_json::Value;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let m = sim::Model::from_urdf_file(&args[1]).unwrap();
    let mut d = sim::Data::new(&m);
    let text = std::fs::read_to_string(&args[2]).unwrap();
    let mut errs = vec![];
    let mut free = vec![];
    for (i, line) in text.lines().enumerate().skip(1) {
        let v: Value = serde_json::from_str(line).unwrap();
        let f = |k: &str| v[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<f64>>();
        let (q, qv, a, nq, nqv) = (f("qpos"), f("qvel"), f("action"), f("next_qpos"), f("next_qvel"));
        sim::set_state(&m, &mut d, &q, &qv).unwrap();
        let ncon = d.contacts.len();
        let nefc = d.efc.n;
        d.ctrl.copy_from_slice(&a);
        for _ in 0..m.frame_skip { sim::step(&m, &mut d); }
        let e = d.qpos.iter().zip(&nq).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        let ev = d.qvel.iter().zip(&nqv).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        let c = v["nefc"].as_u64().unwrap() == 0 && v["next_nefc"].as_u64().unwrap() == 0;
        if c { free.push(e); }
        errs.push(e);
        if args.len() > 3 { println!("{i} ncon {ncon}/{} nefc {nefc}/{} qerr {e:.3e} verr {ev:.3e}", v["ncon"], v["nefc"]); }
    }
    let mut s = errs.clone(); s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut fr = free.clone(); fr.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("lines {} median {:.3e} p95 {:.3e} max {:.3e}; free {} median {:.3e} max {:.3e}", s.len(), s[s.len()/2], s[s.len()*95/100], s[s.len()-1], fr.len(), fr.get(fr.len()/2).unwrap_or(&0.0), fr.last().unwrap_or(&0.0));
}
