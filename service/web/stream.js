// The DAG's bytes by HTTP Range requests, one section at a time, with the
// bytes counted as they arrive. Every request carries If-Range with the
// checksum the /meta gave (the ETag): a file rebuilt meanwhile answers 200
// with the whole new file instead, and the stream stops and says so rather
// than mixing levels of two files. No cookies or credentials go with them.

export class StreamError extends Error {}

// The bytes [offset, offset + length) of the DAG at `url`; onBytes(n) is
// called for every n bytes received.
export async function fetchRange(url, checksum, offset, length, onBytes) {
  const response = await fetch(url, {
    headers: { Range: `bytes=${offset}-${offset + length - 1}`, 'If-Range': `"${checksum}"` },
    credentials: 'omit',
    referrerPolicy: 'no-referrer',
    cache: 'no-store',
  });
  if (response.status === 200) throw new StreamError('the DAG changed on the server while it streamed: reload the page');
  if (response.status !== 206) throw new StreamError(`the server answered ${response.status} to a range of the DAG`);
  const range = response.headers.get('Content-Range') || '';
  const match = /^bytes (\d+)-(\d+)\/(\d+)$/.exec(range);
  if (!match || Number(match[1]) !== offset || Number(match[2]) !== offset + length - 1)
    throw new StreamError(`the server sent the range "${range}", not bytes ${offset}-${offset + length - 1}`);
  const bytes = new Uint8Array(length);
  let got = 0;
  const reader = response.body.getReader();
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    if (got + value.length > length) throw new StreamError('the server sent more bytes than the range holds');
    bytes.set(value, got);
    got += value.length;
    onBytes(value.length);
  }
  if (got !== length) throw new StreamError(`the range ended after ${got} of ${length} bytes`);
  return bytes;
}
