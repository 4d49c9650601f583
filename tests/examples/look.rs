fn main() {
    let url = std::env::args().nth(1).unwrap();
    let out = std::env::args().nth(2).unwrap();
    let mut b = system_tests::browser::Browser::launch();
    let p = b.open(&url, 1400, 1000);
    let (v, ok) = b.wait_for(&p, "document.getElementById('liveness').textContent === 'live' && window.dashboard.t.length > 30", std::time::Duration::from_secs(10));
    println!("{v} {ok}");
    std::thread::sleep(std::time::Duration::from_secs(2));
    println!("{}", b.evaluate(&p, "document.getElementById('liveness').textContent + ' | ' + document.getElementById('counts').textContent"));
    b.screenshot(&p, std::path::Path::new(&out));
}
